#include "binocle/interrupt.hpp"

#include <atomic>
#include <csignal>

#include <fcntl.h>
#include <unistd.h>

#include "binocle/error.hpp"

namespace binocle {
namespace {

std::atomic<bool> g_interrupted{false};
int g_pipe[2] = {-1, -1};

void wake() {
  if (g_pipe[1] >= 0) {
    const char c = 1;
    [[maybe_unused]] const ssize_t n = ::write(g_pipe[1], &c, 1);  // async-signal-safe; full pipe = already woken
  }
}

void on_signal(int) {
  g_interrupted.store(true);
  wake();
}

}  // namespace

void install_interrupt_handlers() {
  if (g_pipe[0] < 0) {
    if (::pipe2(g_pipe, O_CLOEXEC | O_NONBLOCK) != 0) g_pipe[0] = g_pipe[1] = -1;
  }
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;  // poll() returns EINTR anyway; other calls keep their old behaviour
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
  if (g_interrupted.load()) wake();
}

bool interrupted() { return g_interrupted.load(); }

void request_interrupt() {
  g_interrupted.store(true);
  wake();
}

int interrupt_fd() { return g_pipe[0]; }

void throw_if_interrupted() {
  if (interrupted()) throw Error(ExitCode::interrupted, "interrupted");
}

}  // namespace binocle
