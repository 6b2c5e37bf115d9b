#!/usr/bin/env python3
"""Broken agent for tests/agents.rs: keeps the contract in every way but time. It
answers each measurement 2 ms after it came (P_i = D_i), so at 1 kHz it falls
further behind every tick: a controller too slow for the plant's rate."""
import os, sys, time
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../agent/python"))
from bess_agent import Agent, Setpoint  # noqa: E402


class AnswersSlowly(Agent):
    def step(self, m):
        time.sleep(0.002)
        return Setpoint(power=m.load)


AnswersSlowly().main()
