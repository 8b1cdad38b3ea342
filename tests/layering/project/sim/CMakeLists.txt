add_library(seereach_sim STATIC sim.c)
target_link_libraries(seereach_sim PUBLIC seereach_core)
