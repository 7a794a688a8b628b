target_link_libraries(${RELAZY_TEST} PRIVATE relazy_sim_drive)
