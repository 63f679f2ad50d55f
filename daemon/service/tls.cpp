// SPDX-License-Identifier: BSD-3-Clause
#include "service/tls.hpp"

#include <cerrno>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <stdexcept>

namespace lodestone::service
{

namespace
{
std::string ssl_error()
{
	char b[256];
	ERR_error_string_n(ERR_get_error(), b, sizeof(b));
	return b;
}
} // namespace

TlsContext::TlsContext(const std::string &cert, const std::string &key)
{
	ctx_ = SSL_CTX_new(TLS_server_method());
	if (!ctx_) {
		throw std::runtime_error("tls: " + ssl_error());
	}
	SSL_CTX_set_min_proto_version(ctx_, TLS1_2_VERSION);
	SSL_CTX_set_mode(ctx_, SSL_MODE_ENABLE_PARTIAL_WRITE | SSL_MODE_ACCEPT_MOVING_WRITE_BUFFER);
	if (SSL_CTX_use_certificate_chain_file(ctx_, cert.c_str()) != 1) {
		const std::string e = ssl_error();
		SSL_CTX_free(ctx_);
		throw std::runtime_error("tls.cert " + cert + ": " + e);
	}
	if (SSL_CTX_use_PrivateKey_file(ctx_, key.c_str(), SSL_FILETYPE_PEM) != 1 ||
	    SSL_CTX_check_private_key(ctx_) != 1) {
		const std::string e = ssl_error();
		SSL_CTX_free(ctx_);
		throw std::runtime_error("tls.key " + key + ": " + e);
	}
}

TlsContext::~TlsContext()
{
	SSL_CTX_free(ctx_);
}

TlsConn::TlsConn(const TlsContext &ctx, int fd)
{
	ssl_ = SSL_new(ctx.get());
	if (ssl_) {
		SSL_set_fd(ssl_, fd);
		SSL_set_accept_state(ssl_);
	}
}

TlsConn::~TlsConn()
{
	SSL_free(ssl_);
}

ssize_t TlsConn::result(int rc)
{
	if (rc > 0) {
		want_write_ = false;
		return rc;
	}
	switch (SSL_get_error(ssl_, rc)) {
	case SSL_ERROR_WANT_READ:
		want_write_ = false;
		return -EAGAIN;
	case SSL_ERROR_WANT_WRITE:
		want_write_ = true;
		return -EAGAIN;
	case SSL_ERROR_ZERO_RETURN:
		return 0;
	default:
		ERR_clear_error();
		return -EPROTO;
	}
}

ssize_t TlsConn::read(void *buf, std::size_t len)
{
	if (!ssl_) {
		return -ENOMEM;
	}
	return result(SSL_read(ssl_, buf, static_cast<int>(len)));
}

ssize_t TlsConn::write(const void *buf, std::size_t len)
{
	if (!ssl_) {
		return -ENOMEM;
	}
	return result(SSL_write(ssl_, buf, static_cast<int>(len)));
}

} // namespace lodestone::service
