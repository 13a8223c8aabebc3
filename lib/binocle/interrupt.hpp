// SIGINT/SIGTERM: a flag that long loops check, and a file descriptor that becomes readable when
// a signal arrives, so a blocked read (stdin) can wait on both with poll() and stop at once.
#pragma once

namespace binocle {

// Installs the SIGINT/SIGTERM handlers (idempotent); tool_main calls it.
void install_interrupt_handlers();

// Set when SIGINT/SIGTERM arrived (or request_interrupt() was called).
bool interrupted();
void request_interrupt();

// Readable once interrupted; -1 before install_interrupt_handlers().
int interrupt_fd();

// Throws Error(ExitCode::interrupted) when interrupted.
void throw_if_interrupted();

}  // namespace binocle
