"""A child process for the signal tests: `cell run --execute --yes` on faked hardware.

    python -m tests.safety.fake_cell_process WORKDIR LOG

The arms are fake RTDE interfaces streaming in real time (2 ms per control period); the
grippers are loopback URCap servers; the cameras replay a capture of the simulated cell
with a bar on the table. Every servoStop / stopJ and every gripper SET is appended to LOG
as it happens, and "STREAMING" is printed on stdout when the first arm motion has begun,
(once both arms stream) so the parent knows when to send its signal without sleeping.
"""

from __future__ import annotations

import os
import sys
import threading
from importlib import resources
from pathlib import Path

import numpy as np


def main(workdir: Path, log_path: Path) -> int:
    import cell.backends.ur_rtde_arm as ur_rtde_arm
    import cell.grasp_sources as grasp_sources
    import cell.pick_lift as pick_lift
    from cell.backends.sim import sim_bimanual_cell
    from cell.cli import main as cell_main
    from perception.capture import write_capture
    from robots import load_cell
    from robots.cell_config import DEFAULT_CELL_FILE
    from sim_cell.sim_cell import SimCell
    from tests.cell.robotiq_loopback import LoopbackRobotiq
    from tests.cell.scripted_plan import bar_candidates, bar_object, scripted_plan
    from tests.cell.test_ur_rtde_arm import FakeControl, FakeReceive

    log = os.open(log_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)

    def note(text: str) -> None:
        os.write(log, (text + "\n").encode())

    streaming: set[str] = set()
    lock = threading.Lock()

    class LoggingControl(FakeControl):
        def __init__(self, side: str, q0: np.ndarray) -> None:
            super().__init__(q0, period_sleep=0.002)  # a 500 Hz controller's pace
            self.side = side

        def servoJ(self, q, speed, acceleration, t, lookahead, gain) -> bool:
            with lock:
                if self.side not in streaming:
                    streaming.add(self.side)
                    if len(streaming) == 2:
                        print("STREAMING", flush=True)  # both arms move
            return super().servoJ(q, speed, acceleration, t, lookahead, gain)

        def servoStop(self, a: float = 10.0) -> bool:
            note(f"{self.side} servoStop")
            return super().servoStop(a)

        def stopJ(self, a: float = 2.0, asynchronous: bool = False) -> None:
            note(f"{self.side} stopJ")
            super().stopJ(a, asynchronous)

    class LoggingGripper(LoopbackRobotiq):
        def _handle(self, line: str) -> str:
            if line.startswith("SET"):
                note(f"gripper {self.port} {line}")
            return super()._handle(line)

    cell = load_cell()
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    sim = sim_bimanual_cell(world, camera_noise=False)
    sim.connect()
    write_capture(workdir / "capture", sim.capture())

    controls: dict[str, FakeControl] = {}

    def side_of(host: str) -> str:
        return "left" if host.endswith(".101") else "right"

    def receive(host: str, frequency: float, *deadline: float) -> FakeReceive:
        side = side_of(host)
        controls[side] = LoggingControl(side, cell.q_home[:6] if side == "left" else cell.q_home[6:])
        return FakeReceive(controls[side])

    ur_rtde_arm._rtde_receive = receive
    ur_rtde_arm._rtde_control = lambda host, frequency, *deadline: controls[side_of(host)]
    grasp_sources.ModelGraspSource = lambda checkpoint=None, **kw: bar_candidates
    pick_lift.default_planner = lambda options=None: scripted_plan
    servers = [LoggingGripper(object_count=int(round(255 * (1 - 0.06 / 0.14))), lifetime=120.0) for _ in range(2)]
    for server in servers:
        server.__enter__()
    text = resources.files("robots.data").joinpath(DEFAULT_CELL_FILE).read_text()
    for side, host in (("left", "192.168.1.101"), ("right", "192.168.1.102")):
        text += f'\n[hardware.arms.{side}]\nkind = "ur_rtde"\nhost = "{host}"\n'
    for side, server in zip(("left", "right"), servers):
        text += f'\n[hardware.grippers.{side}]\nkind = "robotiq_socket"\nhost = "127.0.0.1"\nport = {server.port}\npoll_period = 0.002\n'
    for name in ("kinect_left", "kinect_right"):
        text += f'\n[hardware.cameras.{name}]\nkind = "recorded"\nfolder = "{workdir / "capture"}"\n'
    config = workdir / "cell.toml"
    config.write_text(text)
    return cell_main(["run", "--config", str(config), "--execute", "--yes", "--allow-recorded-camera",
                      "--preview", str(workdir / "preview.html")])  # fmt: skip


if __name__ == "__main__":
    code = main(Path(sys.argv[1]), Path(sys.argv[2]))
    sys.stdout.flush()
    os._exit(code)  # the loopback servers' threads are daemons; leave without waiting on them
