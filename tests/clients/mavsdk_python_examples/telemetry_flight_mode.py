# MAVSDK-Python examples/telemetry_flight_mode.py, vendored verbatim from mavlink/MAVSDK-Python at commit 4fab80e453072b8404313ebccb41c5fc04942aa5
# (git blob 42ba1f3ebb2d3a6266ab20a80c03530e76b66700). Copyright (c) 2020, MAVSDK Development Team; BSD 3-Clause License, see LICENSE.txt here.
# Run only through tests/clients/grpc_examples.py, which checks the blob id of the text below the marker and
# substitutes the connection URL (its one change).
# ---- upstream file below, byte for byte ----
#!/usr/bin/env python3

import asyncio
from mavsdk import System


async def print_flight_mode():
    drone = System()
    await drone.connect(system_address="udpin://0.0.0.0:14540")

    print("Waiting for drone to connect...")
    async for state in drone.core.connection_state():
        if state.is_connected:
            print("-- Connected to drone!")
            break

    async for flight_mode in drone.telemetry.flight_mode():
        print("FlightMode:", flight_mode)


if __name__ == "__main__":
    # Start the main function
    asyncio.run(print_flight_mode())
