# The map store (docs/fleet.md "Cluster"): versioned map nodes with idempotent updates, in a SQLite file or in
# Redis; the Redis client the fleet's broker shares.
telemesh_add_stage(storage
  SOURCES redis.cpp map_store.cpp sqlite_map_store.cpp redis_map_store.cpp
  DEPENDS core codec
  PRIVATE_LIBS SQLite::SQLite3 telemesh_hiredis)
