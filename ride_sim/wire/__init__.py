"""What travels between the nodes: topic names and types, CDR, blocks, JointState decoding.

Also the publisher identities. No rclpy (docs/ARCHITECTURE.md).
"""
