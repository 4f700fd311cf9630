# Three puppets, each served by its own daemon (`puppet serve ... --name alice|bob|carol`):
# alice and bob are animatronic heads (alice nods, bob looks around), carol is the marionette (breathing);
# bob comes in half a second after the start.
name: trio
connect: [tcp/127.0.0.1:7447, tcp/127.0.0.1:7448, tcp/127.0.0.1:7449]
rigs:
  alice: {script: ../scripts/nod.yaml}
  bob: {script: ../scripts/look_around.yaml, at: 0.5}
  carol: {script: ../scripts/breathing.yaml}
