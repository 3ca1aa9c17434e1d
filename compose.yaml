# COMETS-PS multi-host deployment of the Lousã mission (docs/deploy.md), one container per host:
# the router (Zenoh router + mission monitor: writes summary.json, report and recording to ./runs),
# the ground station (DACLE, control centre, ground AIIPs) and one service per UAV (its vehicle
# node and on-board AIIPs). The UAVs reach the ground only through the router ("air" network).
#
#     docker compose up --build                  # outputs in ./runs/lousa/
#     MISSION=lousa2 docker compose up           # another run: a new name, a new folder
#
# A run's folder also holds DACLE's durable state: reusing a name resumes that run's state.
#
# Written as JSON-compatible YAML so tests read it without a YAML parser; each command is what
# `comets launch deploy/missions/lousa.toml --role <service>` runs (tests/deploy/test_compose.py).
{
  "name": "comets-lousa",
  "services": {
    "router": {
      "build": ".",
      "image": "comets-ps:latest",
      "command": [
        "comets",
        "launch",
        "deploy/missions/lousa.toml",
        "--role",
        "router",
        "--mission",
        "${MISSION:-lousa}",
        "--seed",
        "2006",
        "--out",
        "/runs/${MISSION:-lousa}",
        "--listen",
        "tcp/0.0.0.0:7447"
      ],
      "networks": [
        "ground",
        "air"
      ],
      "stop_signal": "SIGINT",
      "stop_grace_period": "30s",
      "volumes": [
        "./runs:/runs"
      ],
      "ports": [
        "7447:7447"
      ]
    },
    "ground": {
      "build": ".",
      "image": "comets-ps:latest",
      "command": [
        "comets",
        "launch",
        "deploy/missions/lousa.toml",
        "--role",
        "ground",
        "--mission",
        "${MISSION:-lousa}",
        "--seed",
        "2006",
        "--out",
        "/runs/${MISSION:-lousa}",
        "--connect",
        "tcp/router:7447"
      ],
      "networks": [
        "ground"
      ],
      "stop_signal": "SIGINT",
      "stop_grace_period": "30s",
      "volumes": [
        "./runs:/runs"
      ],
      "depends_on": [
        "router"
      ]
    },
    "marvin": {
      "build": ".",
      "image": "comets-ps:latest",
      "command": [
        "comets",
        "launch",
        "deploy/missions/lousa.toml",
        "--role",
        "marvin",
        "--mission",
        "${MISSION:-lousa}",
        "--seed",
        "2006",
        "--out",
        "/runs/${MISSION:-lousa}",
        "--connect",
        "tcp/router:7447"
      ],
      "networks": [
        "air"
      ],
      "stop_signal": "SIGINT",
      "stop_grace_period": "30s",
      "depends_on": [
        "router"
      ]
    },
    "heliv": {
      "build": ".",
      "image": "comets-ps:latest",
      "command": [
        "comets",
        "launch",
        "deploy/missions/lousa.toml",
        "--role",
        "heliv",
        "--mission",
        "${MISSION:-lousa}",
        "--seed",
        "2006",
        "--out",
        "/runs/${MISSION:-lousa}",
        "--connect",
        "tcp/router:7447"
      ],
      "networks": [
        "air"
      ],
      "stop_signal": "SIGINT",
      "stop_grace_period": "30s",
      "depends_on": [
        "router"
      ]
    },
    "karma": {
      "build": ".",
      "image": "comets-ps:latest",
      "command": [
        "comets",
        "launch",
        "deploy/missions/lousa.toml",
        "--role",
        "karma",
        "--mission",
        "${MISSION:-lousa}",
        "--seed",
        "2006",
        "--out",
        "/runs/${MISSION:-lousa}",
        "--connect",
        "tcp/router:7447"
      ],
      "networks": [
        "air"
      ],
      "stop_signal": "SIGINT",
      "stop_grace_period": "30s",
      "depends_on": [
        "router"
      ]
    }
  },
  "networks": {
    "ground": {},
    "air": {}
  }
}
