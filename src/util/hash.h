// Content hashes (SHA-256, hex) and random tokens, from libsodium.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace yafrid {

// Lower-case hex SHA-256 of the bytes.
std::string sha256_hex(const void* data, size_t size);
inline std::string sha256_hex(std::string_view bytes) {
    return sha256_hex(bytes.data(), bytes.size());
}
// Streams a file through SHA-256; empty string if it cannot be read.
std::string sha256_file_hex(const std::string& path);
// True for 64 lower-case hex digits.
bool is_sha256_hex(std::string_view s);
// `bytes` random bytes from the OS, as hex (2 * bytes characters).
std::string random_token(size_t bytes = 24);
// A password's Argon2id hash in libsodium's self-describing string form (with its salt and
// limits: 64 MiB and 2 passes, libsodium's "interactive" limits). Empty if memory runs out.
std::string password_hash(std::string_view password);
// Whether `password` matches a hash made by password_hash (false for an empty or foreign hash).
bool password_verify(std::string_view hash, std::string_view password);
// Constant-time comparison of two strings (for secrets).
bool secure_equal(std::string_view a, std::string_view b);

}  // namespace yafrid
