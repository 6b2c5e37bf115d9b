#!/usr/bin/env python3
"""Broken agent for tests/agents.rs: announces itself, then never answers a
measurement (a hung controller)."""
import os, sys, time
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../agent/python"))
from bess_agent import Agent  # noqa: E402


class NeverAnswers(Agent):
    def main(self):
        self._open()
        self._announce()
        time.sleep(3600)


NeverAnswers().main()
