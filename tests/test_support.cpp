#include "tests/test_support.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <stdexcept>

#include "tests/test_skip.h"

namespace sb::test {

TempDir::TempDir(const std::string& prefix) {
    std::random_device rd;
    std::filesystem::path base = std::filesystem::temp_directory_path();
    for (int attempt = 0; attempt < 100; ++attempt) {
        std::filesystem::path candidate = base / (prefix + "-" + std::to_string(::getpid()) + "-" +
                                                  std::to_string(rd() % 1000000));
        if (std::filesystem::create_directory(candidate)) {
            path_ = candidate;
            return;
        }
    }
    throw std::runtime_error("cannot create a temporary directory");
}

void skip(const std::string& why) {
    std::cout << "SB_SKIPPED: " << why << std::endl;
    WARN("skipped: " << why);
}

TempDir::~TempDir() {
    const char* keep = std::getenv("SB_KEEP_TEST_DIRS");
    if (keep != nullptr && std::string(keep) == "1") return;
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
}

// Also a program of the tests (sb_add_test_program, build/tests/programs/<name>).
std::filesystem::path executable(const std::string& name) {
    for (const char* sub : {"site_trainer", "coordinator", "examples", "tests/programs"}) {
        std::filesystem::path p = std::filesystem::path(SB_BINARY_DIR) / sub / name;
        if (std::filesystem::is_regular_file(p)) return p;
    }
    // Example programs are built in their own folder: examples/<dir>/<name>.
    std::error_code ec;
    std::filesystem::path examples = std::filesystem::path(SB_BINARY_DIR) / "examples";
    for (const auto& entry : std::filesystem::directory_iterator(examples, ec)) {
        std::filesystem::path p = entry.path() / name;
        if (entry.is_directory() && std::filesystem::is_regular_file(p)) return p;
    }
    throw std::runtime_error("executable not built: " + name);
}

std::filesystem::path data_dir() { return SB_TEST_DATA_DIR; }

std::string bvh_memory_bomb(int joints, int64_t frames, int64_t declared) {
    std::string text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n";
    for (int j = 1; j < joints; ++j) {
        text += "JOINT j" + std::to_string(j) + "\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\n";
    }
    text += "}\nMOTION\nFrames: " + std::to_string(declared >= 0 ? declared : frames) +
            "\nFrame Time: 0.0005\n";
    text.reserve(text.size() + 2 * static_cast<size_t>(frames));
    for (int64_t t = 0; t < frames; ++t) text += "0\n";
    return text;
}

namespace {
std::string slurp(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}
}  // namespace

pid_t spawn_process(const std::vector<std::string>& argv, const std::filesystem::path& out_path,
                    const std::filesystem::path& err_path, bool own_group) {
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error("fork failed");
    if (pid == 0) {
        if (own_group) {
            ::setpgid(0, 0);
            ::signal(SIGINT, SIG_DFL);
        }
        int out_fd = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        int err_fd = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        ::dup2(out_fd, 1);
        ::dup2(err_fd, 2);
        std::vector<char*> args;
        for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
        args.push_back(nullptr);
        ::execv(args[0], args.data());
        ::_exit(127);
    }
    if (own_group) ::setpgid(pid, pid);  // also here, so the group exists before we signal it
    return pid;
}

ProcessResult run_process(const std::vector<std::string>& argv) {
    TempDir scratch("sbproc");
    std::filesystem::path out_path = scratch / "stdout";
    std::filesystem::path err_path = scratch / "stderr";
    const pid_t pid = spawn_process(argv, out_path, err_path);
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0) {
    }
    ProcessResult result;
    if (WIFEXITED(status))
        result.exit_code = WEXITSTATUS(status);
    else if (WIFSIGNALED(status))
        result.exit_code = 128 + WTERMSIG(status);
    result.out = slurp(out_path);
    result.err = slurp(err_path);
    return result;
}

}  // namespace sb::test
