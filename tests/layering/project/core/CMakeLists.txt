add_library(seereach_core STATIC core.c)
