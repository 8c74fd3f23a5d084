# Stages in dependency order (docs/ARCHITECTURE.md); each folder builds telemesh::<stage>.
add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(sim)
