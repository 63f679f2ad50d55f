// SPDX-License-Identifier: BSD-3-Clause
//
// TLS for the TCP listener (OpenSSL): a server context from a PEM certificate and key, and a
// non-blocking per-connection wrapper the event loop drives (read, write, and which readiness
// the handshake or a record is waiting for).
#pragma once

#include <cstddef>
#include <string>
#include <sys/types.h>

typedef struct ssl_ctx_st SSL_CTX;
typedef struct ssl_st SSL;

namespace lodestone::service
{

class TlsContext
{
      public:
	/// @throws std::runtime_error naming the file that failed
	TlsContext(const std::string &cert, const std::string &key);
	~TlsContext();
	TlsContext(const TlsContext &) = delete;
	TlsContext &operator=(const TlsContext &) = delete;
	SSL_CTX *get() const noexcept
	{
		return ctx_;
	}

      private:
	SSL_CTX *ctx_ = nullptr;
};

/// One TLS connection over a non-blocking socket.
class TlsConn
{
      public:
	TlsConn(const TlsContext &ctx, int fd);
	~TlsConn();
	TlsConn(const TlsConn &) = delete;
	TlsConn &operator=(const TlsConn &) = delete;

	/// > 0 bytes, 0 the peer closed, -EAGAIN nothing now, other negative: error
	ssize_t read(void *buf, std::size_t len);
	/// > 0 bytes taken, -EAGAIN try again when wants_write()/wants_read(), other: error
	ssize_t write(const void *buf, std::size_t len);
	/// The last -EAGAIN was waiting for the socket to become writable.
	bool wants_write() const noexcept
	{
		return want_write_;
	}

      private:
	ssize_t result(int rc);
	SSL *ssl_ = nullptr;
	bool want_write_ = false;
};

} // namespace lodestone::service
