#pragma once

#include <string>
#include <vector>

// The site_trainer subcommands. Each `x_command` takes the words after its name and returns an
// exit code (0 ok, 1 runtime error, 2 usage error; see sb::cli): it parses the words into an
// XOptions, calls run_x (the work, nothing printed on stdout; progress goes to stderr) and prints
// the XReport with print(). The XOptions, run_x and print() of each are in x_command.h, so tests
// call run_x in process.
namespace sb::site {

int main(int argc, char** argv);

// inspect --data DIR [--json] [--reconstruct OUT_DIR]: validates a directory of BVH files.
int inspect_command(const std::vector<std::string>& args);
// train --data DIR --style NAME --out MODEL_DIR [...]: trains and writes a model directory.
int train_command(const std::vector<std::string>& args);
// sample --model MODEL_DIR --out DIR [--count N] [--seed S] [--data DIR]: DDIM samples as BVH.
int sample_command(const std::vector<std::string>& args);
// bench [--preset P] [--json] [--threads T]: training and transfer timings (the keys:
// bench_command.cpp).
int bench_command(const std::vector<std::string>& args);

// audit --model M --data TRAIN --holdout HELD [...]: the memorization audit (audit.h).
int audit_command(const std::vector<std::string>& args);

// Federation: keys and publishing.
int keygen_command(const std::vector<std::string>& args);
int publish_command(const std::vector<std::string>& args);

}  // namespace sb::site
