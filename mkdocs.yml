# The documentation site: `mkdocs build --strict` (scripts/test.sh), `mkdocs serve` to read it at 127.0.0.1:8000.
# Pages are organised by what a reader wants to do; docs/figures holds the figures the pages show.
site_name: pvtol-offboard
site_description: MAVLink offboard flight controller for the PVTOL control laws, with a simulated vehicle and mocap over Zenoh
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.snippets:
      # index.md takes the introduction and the set-up commands from README.md (one copy of each)
      base_path: ["."]
      check_paths: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Fly a vehicle:
      - The loopback flight (pvtol demo): flying/demo.md
      - How pvtol fly flies: flying/the-loop.md
      - A real autopilot's SITL: flying/real-sitl.md
      - A real quadcopter: flying/real-quad.md
      - The augmentation ([assist]): flying/augmentation.md
  - Plug in mocap:
      - Mocap over Zenoh: mocap/index.md
      - Bridges per system (pvtol mocap-bridge): mocap/bridges.md
      - ROS 2 drivers: mocap/ros2.md
      - Simulated mocap and external simulators: mocap/simulated.md
      - Import lab recordings (pvtol import): mocap/importers.md
  - The simulated vehicle:
      - pvtol vehicle: simulated-vehicle/index.md
      - What it emulates: simulated-vehicle/emulation.md
      - Real-autopilot behaviours: simulated-vehicle/real-autopilot-behaviours.md
      - How clients see it: simulated-vehicle/clients.md
      - Lockstep: simulated-vehicle/lockstep.md
      - Inside (plant, ground, controllers): simulated-vehicle/internals.md
  - Logs:
      - Overview: logs/index.md
      - Record: logs/record.md
      - Replay on Zenoh: logs/replay.md
      - Controller replay (offline, lockstep): logs/offline-replay.md
      - Report: logs/report.md
      - Live view (Foxglove): logs/live-view.md
  - Results:
      - The paper's scenario: results/paper-scenario.md
      - Loopback flights: results/loopback-flights.md
      - Real autopilots: results/real-autopilots.md
  - Reliability:
      - Hostile input and fuzzing: reliability/index.md
      - Logs on bad disks: reliability/disks.md
      - Security (Zenoh auth, signing): reliability/security.md
      - Several vehicles: reliability/several-vehicles.md
      - Fault campaign (pvtol faults): reliability/faults.md
      - The fault matrix: reliability/fault-matrix.md
      - Monte Carlo: reliability/monte-carlo.md
      - Campaigns at scale: reliability/campaigns-at-scale.md
  - Reference:
      - Configuration: reference/configuration.md
      - Internal contracts: contracts.md
  - Development:
      - Layout and conventions: development/index.md
      - Tests and CI: development/tests.md
      - Benchmarks: development/benchmarks.md
