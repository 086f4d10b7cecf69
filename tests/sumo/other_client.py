"""A second TraCI client beside the co-simulation (make test-sumo-component):
connects to the sumo server on PORT as client 2, steps with it, and checks
that it sees the cars control-itra drives marked (citra.controlled=1).
    usage: other_client.py PORT STEPS"""
import os
import sys

sys.path.append(os.path.join(os.environ["SUMO_HOME"], "tools"))
import traci  # noqa: E402

port, steps = int(sys.argv[1]), int(sys.argv[2])
traci.init(port, label="other")
traci.setOrder(2)
n, marked = 0, set()
while traci.simulation.getMinExpectedNumber() > 0 and n < steps:
    traci.simulationStep()
    n += 1
    for v in traci.vehicle.getIDList():
        if traci.vehicle.getParameter(v, "citra.controlled") == "1":
            marked.add(v)
traci.close()
print(f"other TraCI client: {n} steps, saw {len(marked)} cars marked citra.controlled=1")
sys.exit(0 if n == steps and marked else 1)
