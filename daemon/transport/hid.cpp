// SPDX-License-Identifier: BSD-3-Clause
#include "transport/hid.hpp"

#include <cerrno>
#include <cstring>
#include <hidapi/hidapi.h>
#include <stdexcept>
#include <unistd.h>

namespace lodestone::transport
{

struct HidTag::Dev {
	hid_device *h = nullptr;
	~Dev()
	{
		if (h != nullptr) {
			hid_close(h);
		}
	}
};

HidTag::HidTag(HidTagOptions o) : o_(std::move(o))
{
	if (hid_init() != 0) {
		throw std::runtime_error("hidapi: hid_init failed");
	}
}

HidTag::~HidTag() = default; // hid_exit() is process-wide: left to exit

bool HidTag::connected() const noexcept
{
	return dev_ != nullptr;
}

void HidTag::drop() noexcept
{
	if (dev_ != nullptr) {
		dev_.reset();
		open_path_.clear();
		stats_.unplugs++;
	}
}

bool HidTag::try_open(std::uint64_t now_us) noexcept
{
	if (now_us < next_scan_us_) {
		return false;
	}
	next_scan_us_ = now_us + std::uint64_t{o_.rescan_ms} * 1000u;
	std::string path = o_.path;

	if (path.empty()) {
		hid_device_info *all = hid_enumerate(o_.vid, o_.pid);

		for (hid_device_info *d = all; d != nullptr; d = d->next) {
			if (d->usage_page == LS_HID_USAGE_PAGE && d->path != nullptr) {
				path = d->path;
				break;
			}
		}
		hid_free_enumeration(all);
		if (path.empty()) {
			return false;
		}
	}
	hid_device *h = hid_open_path(path.c_str());

	if (h == nullptr) {
		stats_.open_failures++;
		return false;
	}
	dev_ = std::make_unique<Dev>();
	dev_->h = h;
	open_path_ = path;
	stats_.opens++;
	ls_seq_restart(&seq_);
	return true;
}

bool HidTag::read(ls_envelope &env, int timeout_ms, std::uint64_t now_us) noexcept
{
	if (dev_ == nullptr && !try_open(now_us)) {
		return false;
	}
	// One byte more than a report: a longer report must be seen as longer, not cut.
	std::uint8_t buf[LS_HID_REPORT_LEN * 2];
	int n = hid_read_timeout(dev_->h, buf, sizeof(buf), timeout_ms);

	if (n < 0) {
		drop(); // unplugged (ENODEV, hang-up) or the node went bad
		next_scan_us_ = now_us;
		return false;
	}
	if (n == 0) {
		// Quiet: is the device still there? The kernel removes the hidraw class entry on
		// unplug; a driver that did not wake the reader (or a stale node) is caught here.
		if (now_us >= next_scan_us_) {
			next_scan_us_ = now_us + std::uint64_t{o_.rescan_ms} * 1000u;
			std::string node = open_path_.substr(open_path_.rfind('/') + 1);

			if (access(("/sys/class/hidraw/" + node).c_str(), F_OK) != 0) {
				drop();
				next_scan_us_ = now_us;
			}
		}
		return false;
	}
	stats_.reports++;
	int r = ls_hid_decode(buf, static_cast<std::size_t>(n), &env);

	switch (r) {
	case 0:
		break;
	case LS_HID_SHORT:
		stats_.short_reports++;
		return false;
	case LS_HID_OVERSIZE:
		stats_.oversize++;
		return false;
	case LS_HID_BAD_LENGTH:
		stats_.bad_length++;
		return false;
	default:
		stats_.malformed++;
		return false;
	}
	if (env.which_body == lodestone_v1_Envelope_hello_tag) {
		ls_seq_restart(&seq_); // the tag started a new stream
	}
	int v = ls_seq_check(&seq_, env.seq);

	stats_.duplicate = seq_.duplicate;
	stats_.out_of_order = seq_.out_of_order;
	stats_.lost = seq_.lost;
	if (v < 0) {
		return false;
	}
	stats_.envelopes++;
	return true;
}

} // namespace lodestone::transport
