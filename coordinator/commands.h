#pragma once

#include <string>
#include <vector>

// The coordinator subcommands. Each takes the words after its name and returns an exit code
// (0 ok, 1 runtime error, 2 usage error); see sb::cli.
namespace sb::coord {

int main(int argc, char** argv);

}  // namespace sb::coord
