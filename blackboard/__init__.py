"""A general distributed blackboard (BBCS-style shared memory) on Eclipse Zenoh.

It knows nothing of fires: slots, replicas, codec, QoS channel classes and liveliness only.
"""
