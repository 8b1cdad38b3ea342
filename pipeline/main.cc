#include "pipeline/cli.h"

int main(int argc, char** argv) { return seereach::cli::Main(argc, argv); }
