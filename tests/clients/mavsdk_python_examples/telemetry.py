# MAVSDK-Python examples/telemetry.py, vendored verbatim from mavlink/MAVSDK-Python at commit 4fab80e453072b8404313ebccb41c5fc04942aa5
# (git blob dd973b2121e38e34e9ccf319ffa99a45ec9cb5fb). Copyright (c) 2020, MAVSDK Development Team; BSD 3-Clause License, see LICENSE.txt here.
# Run only through tests/clients/grpc_examples.py, which checks the blob id of the text below the marker and
# substitutes the connection URL (its one change).
# ---- upstream file below, byte for byte ----
#!/usr/bin/env python3

import asyncio
import logging

from mavsdk import System

# Enable INFO level logging by default so that INFO messages are shown
logging.basicConfig(level=logging.INFO)


async def run():
    # Init the drone
    drone = System()
    await drone.connect(system_address="udpin://0.0.0.0:14540")

    # Start the tasks
    _tasks = [
        asyncio.create_task(print_battery(drone)),
        asyncio.create_task(print_gps_info(drone)),
        asyncio.create_task(print_in_air(drone)),
        asyncio.create_task(print_position(drone)),
    ]

    # Keep the program running indefinitely
    exit_event = asyncio.Event()
    await exit_event.wait()


async def print_battery(drone):
    async for battery in drone.telemetry.battery():
        print(f"Battery: {battery.remaining_percent}")


async def print_gps_info(drone):
    async for gps_info in drone.telemetry.gps_info():
        print(f"GPS info: {gps_info}")


async def print_in_air(drone):
    async for in_air in drone.telemetry.in_air():
        print(f"In air: {in_air}")


async def print_position(drone):
    async for position in drone.telemetry.position():
        print(position)


if __name__ == "__main__":
    # Start the main function
    asyncio.run(run())
