# MAVSDK-Python examples/firmware_version.py, vendored verbatim from mavlink/MAVSDK-Python at commit 4fab80e453072b8404313ebccb41c5fc04942aa5
# (git blob 30c5fa11101cc2f3daae218bfa5caef12fdd221f). Copyright (c) 2020, MAVSDK Development Team; BSD 3-Clause License, see LICENSE.txt here.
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
    drone = System()
    await drone.connect(system_address="udpin://0.0.0.0:14540")

    print("Waiting for drone to connect...")
    async for state in drone.core.connection_state():
        if state.is_connected:
            print("-- Connected to drone!")
            break

    info = await drone.info.get_version()
    print(info)


if __name__ == "__main__":
    # Run the asyncio loop
    asyncio.run(run())
