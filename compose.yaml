# COMETS-PS multi-host deployment of the Lousã mission (docs/deploy.md), one container per host:
# the router (Zenoh router + mission monitor: writes summary.json, report and recording to ./runs),
# the ground station (DACLE, control centre, ground AIIPs) and one service per UAV (its vehicle
# node and on-board AIIPs). The UAVs reach the ground only through the router ("air" network).
#
#     docker compose up --build      # ends when the mission is over; outputs in ./runs/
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
        "lousa",
        "--seed",
        "2006",
        "--out",
        "/runs",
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
        "lousa",
        "--seed",
        "2006",
        "--out",
        "/runs",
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
        "lousa",
        "--seed",
        "2006",
        "--out",
        "/runs",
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
        "lousa",
        "--seed",
        "2006",
        "--out",
        "/runs",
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
        "lousa",
        "--seed",
        "2006",
        "--out",
        "/runs",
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
