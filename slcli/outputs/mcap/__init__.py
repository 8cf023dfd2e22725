"""The MCAP log: protobuf encoder, channels, Foxglove scene, container."""
