"""What travels between the nodes: topic names and types, the CDR encoding, blocks of steps,
JointState decoding and publisher identities. No rclpy (docs/ARCHITECTURE.md)."""
