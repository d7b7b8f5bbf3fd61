// The `dcm` command line: flag parsing and the commands (predict,
// upload-scene, scenes, versions, pin, rollback, reload, health, metrics,
// status) over dcm::client::Client. client_main.cc only calls RunCli.
//
// Exit codes: 0 ok; 1 the RPC (or the server's health / metrics endpoint)
// failed, with one line "dcm: <command>: <CODE>: <message>" on stderr;
// 2 a usage error (bad flags, unreadable or malformed input files).
#ifndef DCM_CLIENT_COMMANDS_H_
#define DCM_CLIENT_COMMANDS_H_

namespace dcm::client {

// `dcm upload-scene`'s deadline unless --deadline-ms is given (every other
// command: 10 s). The server decodes, encodes and publishes the map before
// it answers; this covers the largest image it accepts with a margin
// (measurements in server/README.md "Uploads").
inline constexpr int kDefaultUploadDeadlineMs = 120000;

// Runs the command line; returns the exit code.
int RunCli(int argc, char** argv);

}  // namespace dcm::client

#endif  // DCM_CLIENT_COMMANDS_H_
