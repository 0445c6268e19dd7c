// Removal of a run's partial output files when a signal ends it (SIGINT, SIGTERM, SIGHUP, SIGQUIT),
// so that an output file exists exactly when the run succeeded (docs/replay.md) and a re-run is not
// refused with "exists". The handler only calls unlink(), signal() and raise(), which are
// async-signal-safe, then ends the process with the signal's default action (exit status 128+N in a
// shell). Host tools only: one process-wide list of at most kMaxGuardedFiles paths.
#pragma once

#include <cstddef>
#include <string>

namespace elbowcal::recording {

constexpr std::size_t kMaxGuardedFiles = 4;

/// Installs the handler once (later calls do nothing); signals already ignored stay ignored.
void install_output_guard();
/// Adds a file this run has just created: a signal from now on removes it. False when the list is full
/// or the path is longer than 4095 bytes (then the file is not guarded).
bool guard_output(const std::string& path);
/// Forgets every guarded file (the run has finished: its files stay, or it removed them itself).
void release_outputs();

}  // namespace elbowcal::recording
