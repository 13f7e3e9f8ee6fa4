// site_trainer: runs at a site, next to the private motion data. Thin: all work is in sb_site.
#include "site_trainer/commands.h"

int main(int argc, char** argv) { return sb::site::main(argc, argv); }
