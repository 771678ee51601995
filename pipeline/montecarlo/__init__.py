"""The Monte-Carlo closed loop: seeded rollouts, plants, tasks and backends, the streaming collector, memory and statistics."""
