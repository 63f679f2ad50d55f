// SPDX-License-Identifier: BSD-3-Clause
#include "transport/usb.hpp"

#include <cerrno>
#include <cstring>
#include <libusb-1.0/libusb.h>
#include <netdb.h>
#include <poll.h>
#include <stdexcept>
#include <sys/socket.h>
#include <unistd.h>

namespace lodestone::transport
{

struct UsbPhone::Impl {
	libusb_context *ctx = nullptr;
	libusb_device_handle *h = nullptr;
	int iface = -1;
	std::uint8_t ep_in = 0, ep_out = 0;

	void close_handle()
	{
		if (h != nullptr) {
			if (iface >= 0) {
				libusb_release_interface(h, iface);
			}
			libusb_close(h);
			h = nullptr;
			iface = -1;
		}
	}
	~Impl()
	{
		close_handle();
		if (ctx != nullptr) {
			libusb_exit(ctx);
		}
	}
};

UsbPhone::UsbPhone(UsbPhoneOptions o) : o_(o), p_(std::make_unique<Impl>())
{
	if (libusb_init(&p_->ctx) != 0) {
		throw std::runtime_error("libusb: libusb_init failed");
	}
}

UsbPhone::~UsbPhone() = default;

bool UsbPhone::connected() const noexcept
{
	return p_->h != nullptr;
}

void UsbPhone::drop() noexcept
{
	if (p_->h != nullptr) {
		p_->close_handle();
		where_.clear();
		stats_.unplugs++;
	}
}

void UsbPhone::reset() noexcept
{
	if (p_->h != nullptr) {
		(void)libusb_reset_device(p_->h);
		drop();
	}
}

namespace
{

// The Lodestone interface of @p dev: number and bulk endpoints. false when it has none.
bool find_interface(libusb_device *dev, int &iface, std::uint8_t &in, std::uint8_t &out)
{
	libusb_config_descriptor *cfg = nullptr;

	if (libusb_get_active_config_descriptor(dev, &cfg) != 0 &&
	    libusb_get_config_descriptor(dev, 0, &cfg) != 0) {
		return false;
	}
	bool found = false;

	for (int i = 0; i < cfg->bNumInterfaces && !found; i++) {
		const libusb_interface &itf = cfg->interface[i];

		for (int a = 0; a < itf.num_altsetting && !found; a++) {
			const libusb_interface_descriptor &d = itf.altsetting[a];

			if (d.bInterfaceClass != kUsbClass ||
			    d.bInterfaceSubClass != kUsbSubclass ||
			    d.bInterfaceProtocol != kUsbProtocol) {
				continue;
			}
			in = out = 0;
			for (int e = 0; e < d.bNumEndpoints; e++) {
				const libusb_endpoint_descriptor &ep = d.endpoint[e];

				if ((ep.bmAttributes & 3) != LIBUSB_TRANSFER_TYPE_BULK) {
					continue;
				}
				if (ep.bEndpointAddress & LIBUSB_ENDPOINT_IN) {
					in = ep.bEndpointAddress;
				} else {
					out = ep.bEndpointAddress;
				}
			}
			if (in != 0 && out != 0) {
				iface = d.bInterfaceNumber;
				found = true;
			}
		}
	}
	libusb_free_config_descriptor(cfg);
	return found;
}

} // namespace

bool UsbPhone::try_open(std::uint64_t now_us) noexcept
{
	if (now_us < next_scan_us_) {
		return false;
	}
	next_scan_us_ = now_us + std::uint64_t{o_.rescan_ms} * 1000u;
	// A fresh context per scan: libusb's device list follows udev's hot-plug events, and
	// where no udevd runs (an initramfs, a minimal gateway image) it would never see a phone
	// plugged in after start. A new context enumerates sysfs again.
	libusb_context *fresh = nullptr;

	if (libusb_init(&fresh) == 0) {
		libusb_exit(p_->ctx);
		p_->ctx = fresh;
	}
	libusb_device **list = nullptr;
	ssize_t n = libusb_get_device_list(p_->ctx, &list);
	bool ok = false;

	for (ssize_t i = 0; i < n && !ok; i++) {
		libusb_device_descriptor dd{};
		int iface = -1;
		std::uint8_t in = 0, out = 0;

		if (libusb_get_device_descriptor(list[i], &dd) != 0 ||
		    (o_.vid != 0 && dd.idVendor != o_.vid) ||
		    (o_.pid != 0 && dd.idProduct != o_.pid) ||
		    !find_interface(list[i], iface, in, out)) {
			continue;
		}
		libusb_device_handle *h = nullptr;

		if (libusb_open(list[i], &h) != 0) {
			stats_.open_failures++;
			continue;
		}
		(void)libusb_set_auto_detach_kernel_driver(h, 1);
		if (libusb_claim_interface(h, iface) != 0) {
			stats_.open_failures++;
			libusb_close(h);
			continue;
		}
		p_->h = h;
		p_->iface = iface;
		p_->ep_in = in;
		p_->ep_out = out;
		where_ = std::to_string(libusb_get_bus_number(list[i])) + "-" +
			 std::to_string(libusb_get_device_address(list[i]));
		stats_.opens++;
		ok = true;
	}
	if (list != nullptr) {
		libusb_free_device_list(list, 1);
	}
	return ok;
}

std::size_t UsbPhone::read(std::uint8_t *buf, std::size_t cap, int timeout_ms,
			   std::uint64_t now_us) noexcept
{
	if (p_->h == nullptr && !try_open(now_us)) {
		if (timeout_ms > 0) {
			poll(nullptr, 0, timeout_ms < 50 ? timeout_ms : 50);
		}
		return 0;
	}
	int got = 0;
	int r = libusb_bulk_transfer(p_->h, p_->ep_in, buf, static_cast<int>(cap), &got,
				     static_cast<unsigned>(timeout_ms > 0 ? timeout_ms : 1));

	if (r == 0 || r == LIBUSB_ERROR_TIMEOUT || r == LIBUSB_ERROR_OVERFLOW) {
		// A timeout may still have carried data; an overflow delivered cap bytes.
		stats_.bytes_in += static_cast<std::uint64_t>(got);
		return static_cast<std::size_t>(got);
	}
	stats_.transfer_errors++;
	drop();
	next_scan_us_ = now_us;
	return 0;
}

int UsbPhone::write(const std::uint8_t *buf, std::size_t len) noexcept
{
	if (p_->h == nullptr) {
		return -ENOTCONN;
	}
	int sent = 0;
	int r = libusb_bulk_transfer(p_->h, p_->ep_out, const_cast<std::uint8_t *>(buf),
				     static_cast<int>(len), &sent, o_.write_timeout_ms);

	stats_.bytes_out += static_cast<std::uint64_t>(sent);
	if (r == 0) {
		return 0;
	}
	if (r == LIBUSB_ERROR_TIMEOUT) {
		stats_.write_timeouts++;
		return -ETIMEDOUT;
	}
	stats_.transfer_errors++;
	drop();
	return -ENODEV;
}

// ---- the usbmux-style bridge ------------------------------------------------------------

namespace
{

int tcp_connect(const std::string &hostport)
{
	auto colon = hostport.rfind(':');

	if (colon == std::string::npos) {
		return -EINVAL;
	}
	std::string host = hostport.substr(0, colon), port = hostport.substr(colon + 1);
	addrinfo hints{}, *res = nullptr;

	hints.ai_socktype = SOCK_STREAM;
	if (getaddrinfo(host.c_str(), port.c_str(), &hints, &res) != 0) {
		return -EHOSTUNREACH;
	}
	int fd = -ECONNREFUSED;

	for (addrinfo *a = res; a != nullptr; a = a->ai_next) {
		int s = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);

		if (s < 0) {
			continue;
		}
		if (connect(s, a->ai_addr, a->ai_addrlen) == 0) {
			fd = s;
			break;
		}
		fd = -errno;
		close(s);
	}
	freeaddrinfo(res);
	return fd;
}

} // namespace

UsbBridge::UsbBridge(UsbPhone &phone, std::string daemon)
    : phone_(phone), daemon_(std::move(daemon))
{
}

UsbBridge::~UsbBridge()
{
	close_tcp();
}

void UsbBridge::close_tcp() noexcept
{
	if (fd_ >= 0) {
		close(fd_);
		fd_ = -1;
	}
	conn_ = 0;
}

void UsbBridge::pump(int timeout_ms, std::uint64_t now_us) noexcept
{
	std::uint8_t buf[16384];
	std::size_t n = phone_.read(buf, sizeof(buf), timeout_ms, now_us);

	// The phone went away (or came back as a new connection): so does its TCP connection.
	if (fd_ >= 0 && phone_.connection() != conn_) {
		close_tcp();
	}
	if (!phone_.connected()) {
		return;
	}
	if (fd_ < 0) {
		int fd = tcp_connect(daemon_);

		if (fd < 0) {
			stats_.connect_failures++;
			return; // the bytes read are lost; the phone's seq shows the gap
		}
		fd_ = fd;
		conn_ = phone_.connection();
		stats_.connections++;
	}
	for (std::size_t off = 0; off < n;) {
		ssize_t w = send(fd_, buf + off, n - off, MSG_NOSIGNAL);

		if (w <= 0) {
			close_tcp();
			return;
		}
		off += static_cast<std::size_t>(w);
		stats_.to_daemon += static_cast<std::uint64_t>(w);
	}
	for (;;) {
		pollfd p{fd_, POLLIN, 0};

		if (poll(&p, 1, 0) <= 0) {
			return;
		}
		ssize_t r = recv(fd_, buf, sizeof(buf), MSG_DONTWAIT);

		if (r <= 0) {
			// lodestoned closed (auth failure, a Hello that did not arrive intact,
			// shutdown). The phone's next bytes would not start with a Hello, so a new
			// TCP connection would be refused too: reset its USB connection instead,
			// which makes it start a new stream, Hello first.
			close_tcp();
			stats_.daemon_closed++;
			phone_.reset();
			return;
		}
		if (phone_.write(buf, static_cast<std::size_t>(r)) != 0) {
			stats_.dropped_to_phone += static_cast<std::uint64_t>(r);
			return;
		}
		stats_.to_phone += static_cast<std::uint64_t>(r);
	}
}

} // namespace lodestone::transport
