#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

// A program running in the background while a test talks to it (`coordinator serve`), with its
// output in files. The destructor kills it (SIGKILL) if it still runs: no process outlives a test.
namespace sb::test {

class BackgroundProcess {
public:
    BackgroundProcess(const std::vector<std::string>& argv, const std::filesystem::path& log_dir);
    ~BackgroundProcess();
    BackgroundProcess(const BackgroundProcess&) = delete;
    BackgroundProcess& operator=(const BackgroundProcess&) = delete;

    pid_t pid() const { return pid_; }
    void signal(int sig) const;
    // The exit code (128 + signal when killed) once it exits within `timeout`.
    std::optional<int> wait(std::chrono::milliseconds timeout);
    // Whether it has stopped (SIGSTOP) since the last look; does not wait. Each stop is seen once.
    bool stopped();
    std::string out() const;
    std::string err() const;

private:
    pid_t pid_ = -1;
    std::optional<int> exit_code_;
    std::filesystem::path out_path_;
    std::filesystem::path err_path_;
};

// The first line of `path` once the file exists and holds a complete line, or nothing.
std::optional<std::string> wait_for_line(const std::filesystem::path& path,
                                         std::chrono::milliseconds timeout);

}  // namespace sb::test
