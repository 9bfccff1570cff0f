# MAVSDK-Python examples/all_params.py, vendored verbatim from mavlink/MAVSDK-Python at commit 4fab80e453072b8404313ebccb41c5fc04942aa5
# (git blob 62aeeda0715dd0b71719da7d476e2758fe84ce35). Copyright (c) 2020, MAVSDK Development Team; BSD 3-Clause License, see LICENSE.txt here.
# Run only through tests/clients/grpc_examples.py, which checks the blob id of the text below the marker and
# substitutes the connection URL (its one change).
# ---- upstream file below, byte for byte ----
#!/usr/bin/env python3

import asyncio
from mavsdk import System


async def run():
    # Connect to the drone
    drone = System()
    await drone.connect(system_address="udpin://0.0.0.0:14540")

    # Get the list of parameters
    all_params = await drone.param.get_all_params()

    # Iterate through all int parameters
    for param in all_params.int_params:
        print(f"{param.name}: {param.value}")

    for param in all_params.float_params:
        print(f"{param.name}: {param.value}")


# Run the asyncio loop
asyncio.run(run())
