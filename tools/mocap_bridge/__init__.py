"""``pvtol mocap-bridge``: a real motion-capture system streamed onto ``mocap/<body>/pose`` (native v1 on Zenoh).

- ``natnet_client``: a pure-Python NatNet client (OptiTrack Motive);
- ``sources``: what each system gives per frame (``Observation``s in the system's own axes), NatNet through the
  client, Vicon / Qualisys / VRPN / OptiTrack through ``motioncapture`` (libmotioncapture);
- ``publisher``: body selection and renaming, the frame mapping to NED/FRD (``interfaces.frames.system_frame``),
  seq numbering and one Zenoh publisher per body;
- ``stats``: rates and latencies for the status line;
- ``run``: the loop, the reconnects, the "nothing arrives" error.

The bridge is its own process and depends only on ``interfaces`` (and the optional ``motioncapture`` package).
"""
