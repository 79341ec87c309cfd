"""The node graph from a configuration, in plain Python (instead of a launch file).

    from forgeplus_bringup.config import GraphConfig
    from forgeplus_bringup.graph import Graph

    with Graph(GraphConfig(gripper="robotiq_2f140", disturbance="slip_tilt", recovery="supervisor")) as g:
        print(g.status())
        print(g.run_episode(seed=0))          # the control node's record + the evaluator's verdict
        g.swap_supervisor("reasoned")         # another supervisor while the graph runs

Or from YAML: ``.venv/bin/python -m forgeplus_bringup.graph --config graph.yaml`` starts the
graph, reports status and keeps it up until Ctrl-C. Every process runs in the confined
DDS environment of :mod:`.ros_env` with a per-run domain id, and keeps its log under
``log_dir``. The sim, control and evaluator each run in their own process, or, with
``compose: true``, together in one (:mod:`forgeplus_eval.composed`); the supervisor always in its own.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import time
import uuid
from pathlib import Path
from typing import Any

from forgeplus_control.control_node import ControlParameters
from forgeplus_sim.identity import parse_identity
from forgeplus_sim.transport.matching import wait_until
from forgeplus_sim.transport.params import CellParameters
from forgeplus_sim.transport.names import (CLOCK, COMMAND, CONTACT, ENCODE_SIGNATURE, EPISODE_EVENTS, GRAPH_SERVICES,
                                           JOINT_STATES, PART_POSE, RUN_EPISODE, SELECT_RECOVERY, SET_BUDGET, WRENCH)

from .config import GraphConfig, load_config
from .errors import BringupError, EpisodeMismatch, NodeDied, SharedDomain
from .process import NodeProcess, scheduling_of
from .ros_env import avoid_domain, claim_domain, confined_env, domain_id_for_run, release_domain

RECORDED = (CONTACT, WRENCH, JOINT_STATES, PART_POSE, COMMAND, CLOCK)  # the evaluator's per-tick topics
NODES_SPLIT = ("evaluator", "sim", "encoder", "supervisor", "control")
NODES_COMPOSED = ("fast", "encoder", "supervisor")
SERVED_BY = {RUN_EPISODE: "control", ENCODE_SIGNATURE: "encoder", SET_BUDGET: "supervisor",
             SELECT_RECOVERY: "supervisor"}
# the nodes an episode cannot go on without (sim, control, evaluator, or the process composing
# them): their death ends the episode at once. The slow layer's may not: the control node
# takes the safe default when a decision does not come (the episode says so, ``infrastructure``).
FAST_NODES = ("sim", "control", "evaluator", "fast")
# a graph whose services are not all discovered this long after its start, every node running,
# has the bringup node rejoin the domain (Graph.wait_until_up); nodes start within 3-15 s here
REJOIN_AFTER_S = 30.0
# how long the bringup node listens on a domain for nodes that are not the graph's own before the
# graph's nodes start there: Fast DDS over shared memory discovered a running graph's nodes within
# 0.2-0.5 s here, and within 3.0 s when its first announcements were missed (the next comes 3 s on)
PROBE_S = 3.5
PROBE_TRIES = 8  # automatic domains skipped for foreign nodes before giving up
STOP_S = 4.0  # a node's clean stop takes well under a second here; then it is killed
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # the graph executable's orderly stop

__all__ = ["Graph", "EpisodeCall", "main"]


class Graph:
    """Starts, watches and stops the processes of one graph."""

    def __init__(self, config: GraphConfig, only: tuple[str, ...] = ()) -> None:
        """``only``: start just these nodes (e.g. ``("supervisor",)`` to ask budgets)."""
        names = NODES_COMPOSED if config.compose else NODES_SPLIT
        unknown = [n for n in only if n not in names]
        if unknown:
            raise BringupError(f"no node {unknown[0]!r} in this graph; its nodes: {', '.join(names)}")
        self.config = config
        c = config
        self.out_dir = Path(c.out_dir)
        self.log_dir = Path(c.log_dir) if c.log_dir else self.out_dir / "logs"
        # every graph holds the machine-wide claim of its domain, an explicit one included (a
        # second graph on it is a BringupError naming the holder); an automatic one that turns out
        # to have foreign nodes on it (a graph that took no claim) is given up for another at start
        self._automatic_domain = c.domain_id < 0
        if self._automatic_domain:
            self.domain_id = domain_id_for_run()
        else:
            claim_domain(c.domain_id)
            self.domain_id = c.domain_id
        self._claimed_domain = True
        self.env = confined_env(self.domain_id)
        # this graph's id: its control node and evaluator carry it in every episode event and
        # record, and an answer that does not carry it is not this graph's (EpisodeMismatch)
        self.graph_id = uuid.uuid4().hex[:12]
        self.skipped_domains: list[tuple[int, list[str]]] = []  # (domain, foreign nodes seen there)
        cell = c.model_dump(include={*CellParameters.model_fields, "clock"})  # the sim node's
        evaluator = {"out_dir": str(self.out_dir.resolve()), "graph_id": self.graph_id}
        # the control node's own parameters, each as the configuration holds it
        control = {**c.model_dump(include=set(ControlParameters.model_fields) - {"graph_id"}), "graph_id": self.graph_id}
        self.nodes: dict[str, NodeProcess]
        if c.compose:
            self.nodes = {
                # not real-time: composed, the fast process computes a whole episode without blocking,
                # and two of them (a pool of two workers) would hold both cores from everything else
                "fast": NodeProcess("fast", "forgeplus_eval.composed", self.env, self.log_dir,
                                    {**control, **evaluator}),
                "encoder": NodeProcess("encoder", "forgeplus_llm.encoder_node", self.env, self.log_dir),
                "supervisor": self._supervisor(c.backend, c.backend_options),
            }
        else:
            # the sim and control nodes come first on the cores (SCHED_FIFO where permitted): in
            # lockstep they take turns and block between (their round trip is the tick's critical
            # path: bench_graph.py), in real time they keep the wall clock. The evaluator (its queues
            # 5000 deep) and the slow layer take what is left: niced in lockstep, SCHED_IDLE in real time
            first, behind = ("realtime", "background") if c.clock == "realtime" else ("realtime", "behind")
            self.nodes = {
                "evaluator": NodeProcess("evaluator", "forgeplus_eval.evaluator_node", self.env, self.log_dir,
                                         evaluator, scheduling=behind),
                "sim": NodeProcess("sim", "forgeplus_sim.sim_node", self.env, self.log_dir,
                                   {**cell, "realtime_latency_ticks": int(c.realtime_latency_ticks), "recorders": 1},
                                   scheduling=first),
                "encoder": NodeProcess("encoder", "forgeplus_llm.encoder_node", self.env, self.log_dir,
                                       scheduling=behind),
                "supervisor": self._supervisor(c.backend, c.backend_options, scheduling=behind),
                "control": NodeProcess("control", "forgeplus_control.control_node", self.env, self.log_dir, control,
                                       scheduling=first),
            }
        if only:
            self.nodes = {n: p for n, p in self.nodes.items() if n in only}
        served_by = {**SERVED_BY, RUN_EPISODE: "fast" if c.compose else "control"}
        self._services = tuple(s for s in GRAPH_SERVICES if not only or served_by[s] in only)
        self._saved_env: dict[str, str] | None = None
        self._context: Any = None
        self._node: Any = None
        self._executor: Any = None
        self._episodes_seen = 0
        self.rejoins = 0  # times the bringup node left the domain and joined again (wait_until_up)

    def _supervisor(self, backend: str, options: dict[str, Any], scheduling: str = "normal") -> NodeProcess:
        params = {"backend": backend, **{k: v for k, v in options.items() if v not in (None, "")}}
        return NodeProcess("supervisor", "forgeplus_llm.supervisor_node", self.env, self.log_dir, params,
                           scheduling=scheduling)

    # ---- life cycle -----------------------------------------------------------------
    def start(self, timeout_s: float = 90.0) -> Graph:
        self._saved_env = dict(os.environ)
        try:
            self._join_free_domain()
            for node in self.nodes.values():
                node.start()
            self.wait_until_up(timeout_s)
        except BaseException:
            self.stop()  # nothing of a graph that failed to start is left running
            raise
        return self

    def _join_free_domain(self) -> None:
        """Join the graph's domain with the bringup node and listen for :data:`PROBE_S` for
        nodes that are not the graph's own (its nodes are not started yet: any node there is
        foreign). An automatic domain with foreign nodes is given up for another claimed one
        (:attr:`skipped_domains`); on an explicit one the graph says so on stderr and stays (a
        user's own ROS tools may be listening there on purpose)."""
        for _ in range(PROBE_TRIES):
            os.environ.clear()
            os.environ.update(self.env)  # this process joins the graph's confined domain
            self._join()
            foreign = self.foreign_nodes(PROBE_S)
            if not foreign:
                return
            if not self._automatic_domain:
                print(f"warning: ROS domain {self.domain_id} (domain_id of the configuration) has nodes that are not "
                      f"this graph's: {', '.join(foreign)}", file=sys.stderr, flush=True)
                return
            self.skipped_domains.append((self.domain_id, foreign))
            avoid_domain(self.domain_id)
            self._leave()
            old = self.domain_id
            self.domain_id = domain_id_for_run()  # the next free one (the old is still held: not it)
            release_domain(old)
            self.env = confined_env(self.domain_id, base=self._saved_env)
            for node in self.nodes.values():
                node.env = dict(self.env)
        seen = "; ".join(f"{d}: {', '.join(n)}" for d, n in self.skipped_domains)
        raise BringupError(f"no free ROS domain: {PROBE_TRIES} claimed domains had foreign nodes on them ({seen})")

    def foreign_nodes(self, listen_s: float = 0.0) -> list[str]:
        """The nodes on the graph's domain, discovered within ``listen_s``, that are not this
        graph's: any but the bringup node's before the graph's nodes start."""
        deadline = time.monotonic() + listen_s
        while True:
            self._executor.spin_once(timeout_sec=0.02)
            names = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in self._node.get_node_names_and_namespaces()
                           if not (n == "bringup" and ns == "/"))
            if names or time.monotonic() >= deadline:
                return names

    def shared_topics(self) -> dict[str, int]:
        """The graph's own topics that more than one publisher writes on this domain (a topic
        the graph publishes once: another graph is on the domain), with their publisher counts."""
        counts = {t: self._node.count_publishers(t) for t in (*RECORDED, EPISODE_EVENTS)}
        return {t: n for t, n in counts.items() if n > 1}

    def _join(self) -> None:
        """This process's own participant in the graph's domain: the bringup node."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node("bringup", context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)

    def _leave(self) -> None:
        import rclpy

        if self._node is not None:
            self._executor.shutdown()
            self._node.destroy_node()
            self._node = None
        if self._context is not None:
            rclpy.try_shutdown(context=self._context)
            self._context = None

    def wait_until_up(self, timeout_s: float = 90.0, rejoin_after_s: float = REJOIN_AFTER_S) -> None:
        """Until every service and recorded topic of the graph is discovered. If that takes
        ``rejoin_after_s`` while every node runs, the bringup node leaves the domain and
        joins it again (counted in :attr:`rejoins`): a split graph started from a driver
        that had run graphs before sometimes had its nodes up in 3 s and this process's
        participant never discovering them, until the 90 s ran out (seen twice in sweeps)."""
        def up() -> bool:
            dead = self.dead_nodes()
            if dead:
                raise NodeDied(dead, str(self.log_dir), "during startup")
            services = {name for name, _ in self._node.get_service_names_and_types()}
            return all(s in services for s in self._services) and self._recorded_topics_discovered()

        deadline = time.monotonic() + timeout_s
        while not wait_until(up, max(0.0, min(rejoin_after_s, deadline - time.monotonic())),
                             lambda: self._executor.spin_once(timeout_sec=0.1)):
            if time.monotonic() >= deadline:
                raise TimeoutError(f"the graph did not come up within {timeout_s:g} s "
                                   f"({self.rejoins} rejoin(s) of the bringup node); logs in {self.log_dir}")
            self._leave()
            self._join()
            self.rejoins += 1

    def _recorded_topics_discovered(self) -> bool:
        """Split graph: every recorded topic's publisher and the evaluator's subscription are
        known to discovery. Not what keeps the bag whole (the recorded topics are
        transient-local: a late match still delivers the first ticks); it lets the first
        episode's ticks reach the evaluator as they are written, not as a burst at the match.
        Composed, they travel intra-process."""
        if self.config.compose or "evaluator" not in self.nodes:
            return True
        return all(self._node.count_publishers(t) > 0 and self._node.count_subscribers(t) > 0 for t in RECORDED)

    def dead_nodes(self, names: tuple[str, ...] | None = None) -> dict[str, int | None]:
        """The started nodes (of ``names``, default all) whose process is gone, with exit codes."""
        return {name: n.exit_code() for name, n in self.nodes.items()
                if (names is None or name in names) and n.exit_code() is not None}

    def status(self) -> dict[str, str]:
        return {name: ("running" if n.running() else "stopped") for name, n in self.nodes.items()}

    def scheduling(self) -> dict[str, str]:
        """How the OS schedules each running node (``fifo 50``, ``idle``, ``other nice 0``)."""
        return {name: scheduling_of(n.pid) for name, n in self.nodes.items() if n.running()}

    def stop(self, timeout_s: float = STOP_S) -> dict[str, int | None]:
        """Stop every node at once (SIGINT to each, their clean stops in parallel; SIGKILL to a
        node still there after ``timeout_s``), leave the domain and give its claim back; each
        node's exit code."""
        for node in reversed(list(self.nodes.values())):
            node.request_stop()
        deadline = time.monotonic() + timeout_s
        codes = {name: node.wait_stopped(deadline) for name, node in reversed(list(self.nodes.items()))}
        self._leave()
        if self._saved_env is not None:
            os.environ.clear()
            os.environ.update(self._saved_env)
            self._saved_env = None
        if self._claimed_domain:
            release_domain(self.domain_id)
            self._claimed_domain = False
        return codes

    def __enter__(self) -> Graph:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- use ------------------------------------------------------------------------
    def run_episode(self, seed: int, f_max_n: float = 0.0, timeout_s: float = 600.0) -> dict[str, Any]:
        """One episode on the graph: the control node's record, the evaluator's verdict, and
        ``episode_wall_s`` (the run_episode call, without the wait for the verdict)."""
        return self.start_episode(seed, f_max_n).wait(timeout_s)

    def start_episode(self, seed: int, f_max_n: float = 0.0) -> EpisodeCall:
        """Ask the control node for an episode and return at once (poll or wait on it;
        meanwhile the graph can be changed, e.g. the supervisor swapped). The request carries a
        new ``run_id``, which the answer, every episode event and the evaluator's record must carry."""
        from forgeplus_interfaces.srv import RunEpisode

        client = self._node.create_client(RunEpisode, RUN_EPISODE)
        if not client.wait_for_service(timeout_sec=30.0):
            self._node.destroy_client(client)
            raise TimeoutError(f"no {RUN_EPISODE} service")
        run_id = uuid.uuid4().hex
        future = client.call_async(RunEpisode.Request(seed=int(seed), f_max_n=float(f_max_n), run_id=run_id))
        return EpisodeCall(self, client, future, int(seed), run_id, set(self.dead_nodes()))

    def set_budget(self, object_class: str = "", identity: dict[str, Any] | None = None,
                   timeout_s: float = 60.0) -> dict[str, Any]:
        """The supervisor's validated budget for a catalog ``object_class``, or for an
        ``identity`` (checked here against the identity schema first, so a malformed one
        raises :class:`forgeplus_sim.IdentityError` naming the field before any call).
        Returns the SetBudget response as a dict; a refused request raises ``ValueError``
        with the supervisor's reason."""
        from forgeplus_interfaces.srv import SetBudget

        identity_json = ""
        if identity is not None:
            parse_identity(identity, task=self.config.task, object_class=object_class)
            identity_json = json.dumps(identity)
        r = self._call(SetBudget, SET_BUDGET,
                       SetBudget.Request(task=self.config.task, object_class=object_class,
                                         identity_json=identity_json, answer_within_s=float(timeout_s)),
                       timeout_s, "set_budget")
        if not r.ok:
            raise ValueError(f"set_budget refused: {r.error}")
        return {"f_max_n": r.f_max_n, "valid": r.valid, "backend": r.backend, "fallback_reason": r.fallback_reason,
                "rationale": r.rationale, "record": json.loads(r.record_json or "{}")}

    def _call(self, srv_type: Any, name: str, request: Any, timeout_s: float, what: str) -> Any:
        """One service call from the bringup node, spinning until its answer (or the timeout)."""
        client = self._node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=30.0):
                raise TimeoutError(f"no {name} service")
            future = client.call_async(request)
            deadline = time.monotonic() + timeout_s
            while not future.done():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{what}: no answer within {timeout_s:g} s")
                self._executor.spin_once(timeout_sec=0.05)
            return future.result()
        finally:
            self._node.destroy_client(client)

    def _verdict(self, run_id: str, timeout_s: float) -> dict[str, Any]:
        """The evaluator's record of the episode asked for with ``run_id`` (its line of
        ``episodes.jsonl``)."""
        index = self.out_dir / "episodes.jsonl"
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in (index.read_text().splitlines() if index.exists() else []):
                with contextlib.suppress(json.JSONDecodeError):  # a line being written
                    record = json.loads(line)
                    if record.get("run_id") == run_id:
                        return dict(record)
            dead = self.dead_nodes(("evaluator", "fast"))
            if dead:
                raise NodeDied(dead, str(self.log_dir), "before it recorded the episode's verdict")
            time.sleep(0.05)
        raise TimeoutError(f"the evaluator recorded no verdict of run {run_id} within {timeout_s:g} s")

    def swap_supervisor(self, backend: str, options: dict[str, Any] | None = None, timeout_s: float = 60.0) -> None:
        """Stop the running supervisor and start one with ``backend``, the rest of the graph up."""
        self.nodes["supervisor"].stop()
        self.nodes["supervisor"] = self._supervisor(backend, options or {},
                                                    scheduling=self.nodes["supervisor"].scheduling)
        self.nodes["supervisor"].start()
        self.wait_until_up(timeout_s)


class EpisodeCall:
    """An episode asked of the graph's control node, not yet answered. A fast node that dies
    meanwhile raises :class:`NodeDied` at the next poll (its process is gone: no waiting for a
    timeout); a slow-layer node that dies is named in the result's ``infrastructure``."""

    def __init__(self, graph: Graph, client: Any, future: Any, seed: int, run_id: str, dead_before: set[str]) -> None:
        self.graph, self._client, self._future, self.seed, self.run_id = graph, client, future, seed, run_id
        self._dead_before = dead_before  # e.g. a supervisor killed on purpose before this episode
        self._start = time.perf_counter()
        self._wall_s: float | None = None

    def died(self) -> dict[str, int | None]:
        """The nodes that died since the episode was asked for."""
        return {n: c for n, c in self.graph.dead_nodes().items() if n not in self._dead_before}

    def poll(self, timeout_s: float = 0.05) -> bool:
        """Spin the bringup node once; True when the control node has answered."""
        if not self._future.done():
            self.graph._executor.spin_once(timeout_sec=timeout_s)
            fast = {n: c for n, c in self.died().items() if n in FAST_NODES}
            if fast and not self._future.done():
                self.graph._node.destroy_client(self._client)
                raise NodeDied(fast, str(self.graph.log_dir), f"during episode seed {self.seed}")
        if self._future.done() and self._wall_s is None:
            self._wall_s = time.perf_counter() - self._start
        return self._future.done()

    def wait(self, timeout_s: float = 600.0) -> dict[str, Any]:
        """The control node's record, the evaluator's verdict and ``episode_wall_s``, once each
        is known to be this episode's: the answer, the control node's record and the verdict
        carry this request's ``run_id`` and seed and this graph's id, and no other graph publishes
        on the domain; else :class:`EpisodeMismatch` (the episode is not a result)."""
        deadline = time.monotonic() + timeout_s
        try:
            while not self.poll():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"episode seed {self.seed}: no answer within {timeout_s:g} s")
        finally:
            self.graph._node.destroy_client(self._client)
        answer = self._future.result()
        if not answer.ok:
            raise RuntimeError(f"episode seed {self.seed} failed on the graph: {answer.message}")
        self.graph._episodes_seen += 1
        control = json.loads(answer.result_json)
        self._check("the control node's answer", answer.run_id, control.get("seed"), control.get("graph_id"))
        verdict = self.graph._verdict(self.run_id, 30.0)
        self._check("the evaluator's record", verdict.get("run_id"), verdict.get("seed"), verdict.get("graph_id"))
        shared = self.graph.shared_topics()
        if shared:
            avoid_domain(self.graph.domain_id)  # a graph started here later takes another
            raise SharedDomain(self.graph.domain_id, shared, self.graph.foreign_nodes())
        return {"control": control, "verdict": verdict, "episode_wall_s": self._wall_s,
                "infrastructure": [f"{n} died (exit code {c})" for n, c in self.died().items()]}

    def _check(self, what: str, run_id: object, seed: object, graph_id: object) -> None:
        want = (self.run_id, self.seed, self.graph.graph_id)
        got = (run_id, seed, graph_id)
        if got != want:
            raise EpisodeMismatch(f"{what} is not the episode asked for: run {got[0]!r}, seed {got[1]!r}, graph "
                                  f"{got[2]!r} where run {want[0]!r}, seed {want[1]!r}, graph {want[2]!r} were asked "
                                  f"(ROS domain {self.graph.domain_id})")


class _Stop(KeyboardInterrupt):
    """A stop asked by a signal (SIGTERM, SIGINT, SIGHUP): the graph's orderly stop follows."""


def _stop_on_signals() -> None:
    """SIGTERM (a supervisor, a container runtime, ``timeout``), SIGINT (a terminal's Ctrl-C; also
    when it came in ignored, as a non-interactive shell's background job has it) and SIGHUP all
    raise :class:`_Stop` in the main thread, once: the next one is ignored while the graph stops."""
    def handler(signum: int, _frame: object) -> None:
        _ignore_stop_signals()
        raise _Stop(signal.Signals(signum).name)

    for sig in STOP_SIGNALS:
        signal.signal(sig, handler)


def _ignore_stop_signals() -> None:
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m forgeplus_bringup.graph", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", type=Path, default=None, help="YAML with GraphConfig keys")
    args = p.parse_args(argv)
    try:
        config = load_config(args.config) if args.config else GraphConfig()
        graph = Graph(config)  # a domain_id another graph holds: a BringupError naming the holder
    except (OSError, BringupError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    _stop_on_signals()
    try:
        graph.start()
        print(f"graph up (ROS_DOMAIN_ID={graph.domain_id}, logs in {graph.log_dir}): {graph.status()}", flush=True)
        while all(s == "running" for s in graph.status().values()):
            time.sleep(0.2)
        print(f"a node stopped: {graph.status()}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as stop:
        print(f"stopping ({stop or 'SIGINT'})", file=sys.stderr, flush=True)
        return 0
    except (RuntimeError, TimeoutError, BringupError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    finally:
        _ignore_stop_signals()  # nothing interrupts the stop itself
        print(f"stopped: {graph.stop()}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
