# Stages in dependency order (docs/ARCHITECTURE.md); each folder builds telemesh::<stage>.
add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(sim)
add_subdirectory(eval)
add_subdirectory(preprocess)
add_subdirectory(fusion)
add_subdirectory(meshing)
add_subdirectory(pipeline)
