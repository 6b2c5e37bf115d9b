#!/usr/bin/env python3
"""Broken agent for tests/agents.rs: exits with code 7 before it does anything."""
import sys

sys.exit(7)
