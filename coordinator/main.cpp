// coordinator: registry, server and style transfer. Never reads raw training data.
#include "coordinator/commands.h"

int main(int argc, char** argv) { return sb::coord::main(argc, argv); }
