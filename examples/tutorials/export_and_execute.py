"""Tutorial 3: export a plan and execute it on the simulated robot.

1. Plan a short point-to-point move (key-point spline, neutral -> 12 deg plantarflexion, 4 deg
   inversion) and save the exercise plan (JSON).
2. Export it for other tools: OpenSim storage (.sto, radians), CSV, and a ROS 2
   trajectory_msgs/JointTrajectory (YAML, actuator lengths).
3. Sign it with a station key and execute it on the simulated robot: the Exudyn ankle-foot model
   strapped to the 4-link platform, under the robot's task-space impedance control (thesis Ch 8) and
   its 0.75 ms MIMO actuator-force loop (Ch 7), with the signature and the envelope checked before
   any motion and the safety layer every period after.
4. Compare the executed orientation with the plan.

The first execution on a machine compiles the plant's C code once (a few minutes; cached).

    python examples/tutorials/export_and_execute.py OUT_DIR
"""
import json
import math
import sys
from pathlib import Path

import numpy as np
import yaml

from anklerehab.commands.execute import run_execute
from anklerehab.commands.plan import run_plan
from optimize.export import export_plan, read_table
from plans.format import load_plan
from plans.signing import create_key, sign_plan_file

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/tutorial_execute")
out.mkdir(parents=True, exist_ok=True)

# 1. The plan (angles in rad). plots=False: no PNG figures here.
plan_file = out / "plan.json"
run_plan((0.0, 0.0), (math.radians(12.0), math.radians(4.0)), method="spline", out=plan_file, plots=False)
plan = load_plan(plan_file)
print(f"plan: {len(plan['trajectory']['time_s'])} samples, {plan['trajectory']['time_s'][-1]:.2f} s")

# 2. Exports. Each file is written atomically: a failed export leaves no partial file.
for fmt, name in (("sto", "plan.sto"), ("csv", "plan.csv"), ("ros2", "plan_ros2.yaml")):
    export_plan(plan, fmt, out / name)
# The .sto holds OpenSim's coordinates: ankle_angle_r = -theta_a (OpenSim counts dorsiflexion
# positive), subtalar_angle_r = +theta_s.
header, columns, table = read_table(out / "plan.sto")
print(f"plan.sto: {table.shape[0]} rows, columns {columns[:3]} ...")
ros2 = yaml.safe_load((out / "plan_ros2.yaml").read_text())
# The ROS 2 positions are the actuators' stroke from their retracted length, the zero of the
# prismatic joints of `anklerehab robot urdf` (docs/ros2.rst).
print(f"plan_ros2.yaml: joints {ros2['joint_names']}, {len(ros2['points'])} points")

# 3. Sign the plan: the robot executes only plans signed with its station's key (HMAC). Here a
#    key made for this tutorial in its output folder; a station keeps one (`anklerehab key init`).
key = create_key(out / "station.key", force=True)
signature = sign_plan_file(plan_file, key, signer="tutorial")
print(f"signed by {signature['signer']} with key {signature['key_id']}")
#    Execute on the simulated robot: passive mode (the patient relaxed), impedance controller.
#    run_execute is the `anklerehab execute --sim` command as a function; it verifies the
#    signature, writes plots, the log (log.npz, one row per 3 ms control period) and summary.json.
summary = run_execute(plan_file, out / "execution", controller="impedance", mode="passive", key_file=key.path)
assert summary["signature"]["verified"]
rms = summary["rms_error_deg"]
print(f"executed: completed {summary['completed']}, {len(summary['safety_events'])} safety events, "
      f"RMS error x {rms['x']:.2f}, y {rms['y']:.2f}, z {rms['z']:.2f} deg, "
      f"peak actuator force {summary['peak_actuator_force_N']:.0f} N")

# 4. Desired (the plan's platform orientation, XYZ Euler angles) against measured (the robot's
#    forward kinematics of its actuator lengths) at the end of the move.
log = np.load(out / "execution" / "log.npz")
theta_d, theta = log["theta_d"], log["theta"]
print(f"final orientation: plan {np.degrees(theta_d[-1]).round(2).tolist()} deg, "
      f"robot {np.degrees(theta[-1]).round(2).tolist()} deg")
(out / "tracking.json").write_text(json.dumps({
    "max_error_deg": np.degrees(np.max(np.abs(theta - theta_d), axis=0)).tolist(),
    "final_error_deg": np.degrees(theta[-1] - theta_d[-1]).tolist(),
    "plan_excursion_deg": np.degrees(np.ptp(theta_d, axis=0)).tolist()}, indent=2))
