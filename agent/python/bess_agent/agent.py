"""The agent process loop of agent/CONTRACT.md, with the step left to a subclass."""

import argparse
import ctypes
import dataclasses
import json
import os
import signal
import sys
import time

import iceoryx2 as iox2

from .layouts import EdgeMsg, MeasurementMsg, SetpointMsg, TelemetryMsg

# Exit codes of the contract (bess-hil's README).
OK, ERROR, PLANT_LOST, TERMINATED = 0, 2, 3, 5
CONTRACT_ENV = "BESS_AGENT_CONTRACT"


@dataclasses.dataclass
class Measurement:
    """What the plant measured for this battery at tick ``tick`` (time ``time`` h)."""

    tick: int
    time: float
    soc: float
    load: float
    average_load: float
    links_up: int
    connected: bool


@dataclasses.dataclass
class Setpoint:
    """What the step answers: P_i and, if the agent estimates them, P̂_a and Ê_a."""

    power: float
    power_estimate: float = 0.0
    soc_estimate: float = 0.0


def _monotonic_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def _die_with_parent():
    """PR_SET_PDEATHSIG = SIGKILL: the program never outlives the launcher."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class Agent:
    """One battery agent. Override :meth:`step`; call :meth:`main`."""

    def __init__(self, argv=None):
        p = argparse.ArgumentParser(description=self.__doc__ or "a bess-hil agent")
        p.add_argument("--scenario", required=True)
        p.add_argument("--id", type=int, required=True)
        p.add_argument("--run-id", required=True)
        p.add_argument("--mode", choices=["realtime", "lockstep"], default="realtime")
        self.args, self.extra = p.parse_known_args(argv)
        self.id = self.args.id
        path = os.environ.get(CONTRACT_ENV)
        if not path:
            raise SystemExit(
                f"bess-agent {self.id} (python): {CONTRACT_ENV} is not set; "
                "start this program through `bess-hil run` (agent/CONTRACT.md)"
            )
        with open(path) as f:
            self.contract = json.load(f)
        if self.contract["battery"] != self.id:
            raise SystemExit(
                f"the contract file {path} is battery {self.contract['battery']}'s, not {self.id}'s"
            )
        self.seq = {}

    # -- what a subclass implements ------------------------------------------------

    def step(self, m: Measurement) -> Setpoint:
        """One tick: the measurement in, the setpoint out."""
        raise NotImplementedError

    # -- the contract ----------------------------------------------------------------

    def _header(self, h, service, tick, sim_time):
        self.seq[service] = self.seq.get(service, 0) + 1
        h.sender = self.id
        h.seq = self.seq[service]
        h.tick = tick
        h.sim_time = sim_time
        h.send_stamp_ns = _monotonic_ns()

    def _qos(self, name):
        for s in self.contract["services"]:
            if s["service"] == name:
                return s
        raise KeyError(f"the contract file has no service {name}")

    def _pubsub(self, name, payload):
        try:
            return self._open_pubsub(name, payload)
        except Exception as e:
            raise RuntimeError(
                f"opening {name} with payload {payload.type_name()}: {e!r} "
                "(agent/CONTRACT.md lists the layouts and QoS)"
            ) from None

    def _open_pubsub(self, name, payload):
        q = self._qos(name)
        return (
            self.node.service_builder(iox2.ServiceName.new(name))
            .publish_subscribe(payload)
            .max_publishers(q["publishers"])
            .max_subscribers(q["subscribers"])
            .max_nodes(q["max_nodes"])
            .subscriber_max_buffer_size(q["buffer"])
            .history_size(0)
            .enable_safe_overflow(True)
            .open_or_create()
        )

    def _event(self, name):
        try:
            return self._open_event(name)
        except Exception as e:
            raise RuntimeError(f"opening the event service {name}: {e!r}") from None

    def _open_event(self, name):
        q = self._qos(name)
        return (
            self.node.service_builder(iox2.ServiceName.new(name))
            .event()
            .max_notifiers(q["publishers"])
            .max_listeners(q["subscribers"])
            .max_nodes(q["max_nodes"])
            .open_or_create()
        )

    def _open(self):
        config = iox2.config.default()
        config.global_cfg.prefix = iox2.FileName.new(self.contract["iceoryx2_prefix"])
        config.defaults.publish_subscribe.subscriber_expired_connection_buffer = self.contract[
            "subscriber_expired_connection_buffer"
        ]
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(self.contract["node_name"]))
            .config(config)
            .create(iox2.ServiceType.Ipc)
        )
        me = self.id
        q = self._qos(f"bess/measurement/{me}")
        self.measurements = (
            self._pubsub(f"bess/measurement/{me}", MeasurementMsg)
            .subscriber_builder()
            .buffer_size(q["buffer"])
            .create()
        )
        self.wake = self._event(f"bess/wake/{me}").listener_builder().create()
        self.setpoints = self._pubsub("bess/setpoint", SetpointMsg).publisher_builder().create()
        self.plant = self._event("bess/wake/plant").notifier_builder().create()

    def _announce(self):
        s = SetpointMsg()
        self._header(s.header, "setpoint", 0, 0.0)
        s.ready = 1
        s.pid = os.getpid()
        self.setpoints.send_copy(s)
        self.plant.notify()

    def _answer(self, m, sp: Setpoint):
        s = SetpointMsg()
        self._header(s.header, "setpoint", m.header.tick, m.header.sim_time)
        s.power = sp.power
        s.power_estimate = sp.power_estimate
        s.soc_estimate = sp.soc_estimate
        self.setpoints.send_copy(s)
        self.plant.notify()

    def _node_alive(self):
        """False once iceoryx2 saw SIGINT/SIGTERM (its node wait fails then)."""
        try:
            self.node.wait(iox2.Duration.from_millis(0))
            return True
        except Exception:
            return False

    def main(self):
        """Runs until the plant says stop; exits with the contract's code."""
        _die_with_parent()
        stop = {"now": False}

        def on_signal(*_):
            stop["now"] = True

        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        try:
            self._open()
        except Exception as e:  # an open that fails names the service and why
            print(f"bess-agent {self.id} (python): {e}", file=sys.stderr)
            sys.exit(ERROR)
        deadline_s = float(self.contract.get("plant_deadline_s", 10.0))
        stepped, announced, last_heard = False, 0.0, time.monotonic()
        while True:
            if stop["now"] or not self._node_alive():
                sys.exit(TERMINATED)
            if not stepped and time.monotonic() - announced > 0.05:
                self._announce()
                announced = time.monotonic()
            try:
                self.wake.timed_wait(iox2.Duration.from_millis(20))
            except Exception:
                # A signal interrupts the wait; anything else ends the program too.
                if stop["now"] or not self._node_alive():
                    sys.exit(TERMINATED)
                raise
            pending = []
            while True:
                sample = self.measurements.receive()
                if sample is None:
                    break
                pending.append(MeasurementMsg.from_buffer_copy(sample.payload().contents))
                sample.delete()
            if not pending:
                if time.monotonic() - last_heard > deadline_s:
                    print(
                        f"bess-agent {self.id} (python): no measurement from the plant "
                        f"for {deadline_s} s; stopping",
                        file=sys.stderr,
                    )
                    sys.exit(PLANT_LOST)
                continue
            last_heard = time.monotonic()
            for m in pending:
                if m.stop:
                    sys.exit(OK)
                sp = self.step(
                    Measurement(
                        tick=m.header.tick,
                        time=m.header.sim_time,
                        soc=m.soc,
                        load=m.load,
                        average_load=m.average_load,
                        links_up=m.links_up,
                        connected=bool(m.connected),
                    )
                )
                self._answer(m, sp)
                stepped = True
