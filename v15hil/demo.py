"""``v15 demo``: the main job on its built-in defaults.

The emulated Reis V15 at the pick-and-place start posture: CPU_2's controller
(PI, 100 Hz, through the emulated I/O registers) holds the arm with servo power
on; then the emergency stop input is pressed, the controller opens the servo
enable relays within one cycle, and the brakes hold joints 2 and 3 while joint
1 coasts to rest. Runs in virtual time (lockstep) and prints a short summary.
"""

from __future__ import annotations

import json

import numpy as np

__all__ = ["register", "run_demo"]


def run_demo(hold_s: float = 2.0, after_s: float = 2.0) -> dict:
    from controller.lockstep import LockstepRunner

    with LockstepRunner(homing="skip") as run:
        q0 = np.asarray(run.q_start, dtype=float)
        held = run.run(lambda t: q0, duration_s=hold_s)
        hold_err = np.abs(held.q_true[-1] - q0)
        shoulder_current = float(held.current[-1][1])
        energy_hold = float(held.energy_end)
        run.emulator.set_input("emergency_stop", True)
        stopped = run.run(lambda t: q0, duration_s=after_s)
        off = ~stopped.servo_on
        first_off = float(stopped.t[np.argmax(off)] - stopped.t[0]) if off.any() else None
        q_after = stopped.q_true[off] if off.any() else stopped.q_true[-1:]
        drift = np.max(np.abs(q_after - q_after[0]), axis=0)
        return {
            "posture_rad": q0.round(4).tolist(),
            "hold_s": hold_s,
            "hold_error_mrad": (hold_err * 1e3).round(3).tolist(),
            "shoulder_holding_current_A": round(shoulder_current, 3),
            "energy_holding_J": round(energy_hold, 2),
            "servo_off_after_estop_s": first_off,
            "brakes_engaged": bool(run.emulator.plant.outputs().brake_engaged),
            "motion_after_servo_off_mrad": (drift * 1e3).round(4).tolist(),
            "faults": [str(m) for m in stopped.messages][-3:],
        }


def _cmd(args) -> int:
    summary = run_demo()
    if args.json:
        print(json.dumps(summary))
        return 0
    print("v15 demo: Reis V15 at the pick-and-place start posture (lockstep, virtual time)")
    print(f"  posture (rad)                 {summary['posture_rad']}")
    print(f"  held for {summary['hold_s']} s, error (mrad)  {summary['hold_error_mrad']}")
    print(f"  shoulder holding current      {summary['shoulder_holding_current_A']} A")
    print(f"  energy while holding          {summary['energy_holding_J']} J")
    print(f"  emergency stop -> servo off   {summary['servo_off_after_estop_s']} s")
    print(f"  brakes engaged                {summary['brakes_engaged']}")
    print(f"  motion after servo off (mrad) {summary['motion_after_servo_off_mrad']}"
          "  (joints 2, 3 braked; joint 1 coasts)")
    return 0


def register(sub) -> None:
    p = sub.add_parser("demo", help="the main job: hold the arm, emergency stop, brakes (built-in defaults)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=_cmd)
