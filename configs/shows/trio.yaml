# Three animatronic heads, each served by its own daemon (`puppet serve ... --name alice|bob|carol`):
# alice nods, bob looks around from half a second in, carol nods one second after alice (a canon).
name: trio
connect: [tcp/127.0.0.1:7447, tcp/127.0.0.1:7448, tcp/127.0.0.1:7449]
rigs:
  alice: {script: ../scripts/nod.yaml}
  bob: {script: ../scripts/look_around.yaml, at: 0.5}
  carol: {script: ../scripts/nod.yaml, at: 1.0}
