int core_value(void);
int sim_value(void) { return core_value() + 1; }
