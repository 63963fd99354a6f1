// Where the CLI and providers keep and find a user's API token, and how they read a password.
// A token is looked for in --token-file, then in the file $YAFRID_TOKEN_FILE names, then in what
// `yafrid login` saved for that server in $XDG_CONFIG_HOME/yafrid/credentials.json (or
// ~/.config/...), a file only its owner may read (0600).
#pragma once

#include <filesystem>
#include <string>

#include "util/error.h"

namespace yafrid::cli {

std::filesystem::path credentials_path();
// The token for `server` ("" when there is none anywhere).
Result<std::string> find_token(const std::string& server, const std::string& token_file);
// A token file's content without surrounding white space (refused if it is empty or readable by
// others than its owner, as ssh refuses such private keys).
Result<std::string> read_token_file(const std::filesystem::path& path);
// Writes a token file (0600), replacing what was there.
Status write_token_file(const std::filesystem::path& path, const std::string& token);
Status save_login(const std::string& server, const std::string& user, const std::string& token);
Status forget_login(const std::string& server);
// From the terminal without echo when stdin is one, else a line of stdin.
Result<std::string> read_password(const std::string& prompt);

}  // namespace yafrid::cli
