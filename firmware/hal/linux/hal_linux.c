/* SPDX-License-Identifier: BSD-3-Clause */
#define _GNU_SOURCE /* ppoll */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <string.h>
#include <sys/ioctl.h>
#include <time.h>
#include <unistd.h>

#include <gpiod.h>
#include <linux/spi/spidev.h>

#include "hal_linux.h"

#define SPI_MAX_HZ 20000000u

static int neg_errno(void)
{
	return errno > 0 ? -errno : -EIO;
}

static int spi_setup(int fd)
{
	uint8_t mode = SPI_MODE_0;
	uint8_t bits = 8;
	uint32_t hz = SPI_MAX_HZ;

	if (ioctl(fd, SPI_IOC_WR_MODE, &mode) < 0 ||
	    ioctl(fd, SPI_IOC_WR_BITS_PER_WORD, &bits) < 0 ||
	    ioctl(fd, SPI_IOC_WR_MAX_SPEED_HZ, &hz) < 0) {
		return neg_errno();
	}
	return 0;
}

static struct gpiod_line_request *request_line(struct gpiod_chip *chip, unsigned offset,
					       const char *consumer, bool reset)
{
	struct gpiod_line_settings *s = gpiod_line_settings_new();
	struct gpiod_line_config *lc = gpiod_line_config_new();
	struct gpiod_request_config *rc = gpiod_request_config_new();
	struct gpiod_line_request *req = NULL;

	if (s == NULL || lc == NULL || rc == NULL) {
		errno = ENOMEM;
		goto out;
	}
	if (reset) {
		/* Open drain, logical 1 = high impedance: RSTn released. */
		if (gpiod_line_settings_set_direction(s, GPIOD_LINE_DIRECTION_OUTPUT) < 0 ||
		    gpiod_line_settings_set_drive(s, GPIOD_LINE_DRIVE_OPEN_DRAIN) < 0 ||
		    gpiod_line_settings_set_output_value(s, GPIOD_LINE_VALUE_ACTIVE) < 0) {
			goto out;
		}
	} else {
		if (gpiod_line_settings_set_direction(s, GPIOD_LINE_DIRECTION_INPUT) < 0 ||
		    gpiod_line_settings_set_edge_detection(s, GPIOD_LINE_EDGE_RISING) < 0) {
			goto out;
		}
	}
	if (gpiod_line_config_add_line_settings(lc, &offset, 1, s) < 0) {
		goto out;
	}
	gpiod_request_config_set_consumer(rc, consumer);
	req = gpiod_chip_request_lines(chip, rc, lc);
out:
	gpiod_request_config_free(rc);
	gpiod_line_config_free(lc);
	gpiod_line_settings_free(s);
	return req;
}

int hal_linux_open(struct hal_linux *h, const struct hal_linux_config *c)
{
	const char *consumer = c->consumer != NULL ? c->consumer : "lodestone";
	int ret;

	memset(h, 0, sizeof(*h));
	h->spi_fd = -1;
	h->wake_fd = -1;
	h->irq_line = c->irq_line;
	h->reset_line = c->reset_line;
	h->spi_fd = open(c->spi_device, O_RDWR | O_CLOEXEC);
	if (h->spi_fd < 0) {
		ret = neg_errno();
		goto fail;
	}
	if ((ret = spi_setup(h->spi_fd)) != 0) {
		goto fail;
	}
	h->chip = gpiod_chip_open(c->gpio_chip);
	if (h->chip == NULL) {
		ret = neg_errno();
		goto fail;
	}
	h->rst_req = request_line(h->chip, c->reset_line, consumer, true);
	if (h->rst_req == NULL) {
		ret = neg_errno();
		goto fail;
	}
	h->irq_req = request_line(h->chip, c->irq_line, consumer, false);
	if (h->irq_req == NULL) {
		ret = neg_errno();
		goto fail;
	}
	h->events = gpiod_edge_event_buffer_new(16);
	if (h->events == NULL) {
		ret = -ENOMEM;
		goto fail;
	}
	return 0;
fail:
	hal_linux_close(h);
	return ret;
}

void hal_linux_close(struct hal_linux *h)
{
	if (h->rst_req != NULL) {
		(void)gpiod_line_request_set_value(h->rst_req, h->reset_line,
						   GPIOD_LINE_VALUE_ACTIVE);
		gpiod_line_request_release(h->rst_req);
		h->rst_req = NULL;
	}
	if (h->irq_req != NULL) {
		gpiod_line_request_release(h->irq_req);
		h->irq_req = NULL;
	}
	if (h->events != NULL) {
		gpiod_edge_event_buffer_free(h->events);
		h->events = NULL;
	}
	if (h->chip != NULL) {
		gpiod_chip_close(h->chip);
		h->chip = NULL;
	}
	if (h->spi_fd >= 0) {
		close(h->spi_fd);
		h->spi_fd = -1;
	}
}

int hal_linux_irq_fd(const struct hal_linux *h)
{
	return h->irq_req != NULL ? gpiod_line_request_get_fd(h->irq_req) : -1;
}

int hal_linux_irq_ack(struct hal_linux *h)
{
	int total = 0;
	struct pollfd p = {.fd = hal_linux_irq_fd(h), .events = POLLIN};

	while (poll(&p, 1, 0) > 0 && (p.revents & POLLIN)) {
		int n = gpiod_line_request_read_edge_events(h->irq_req, h->events, 16);

		if (n < 0) {
			return neg_errno();
		}
		if (n == 0) {
			break;
		}
		h->edges += (uint64_t)n;
		total += n;
	}
	return total;
}

/* rx is written by the kernel through the ioctl, invisible to the analyzer. */
static int lx_spi(void *ctx, uint32_t speed_hz, const uint8_t *hdr, size_t hdr_len,
		  const uint8_t *tx, uint8_t *rx, // NOLINT(readability-non-const-parameter)
		  size_t len)
{
	struct hal_linux *h = ctx;
	struct spi_ioc_transfer x[2];

	memset(x, 0, sizeof(x));
	x[0].tx_buf = (uintptr_t)hdr;
	x[0].len = (uint32_t)hdr_len;
	x[0].speed_hz = speed_hz;
	x[1].tx_buf = (uintptr_t)tx;
	x[1].rx_buf = (uintptr_t)rx;
	x[1].len = (uint32_t)len;
	x[1].speed_hz = speed_hz;
	/* bits_per_word 0: the device default, set to 8 at open. */
	int n = ioctl(h->spi_fd, SPI_IOC_MESSAGE(2), x);

	h->spi_transfers++;
	if (n < 0) {
		return neg_errno();
	}
	return (size_t)n == hdr_len + len ? 0 : -EIO;
}

static int lx_reset(void *ctx, bool asserted)
{
	struct hal_linux *h = ctx;
	enum gpiod_line_value v = asserted ? GPIOD_LINE_VALUE_INACTIVE : GPIOD_LINE_VALUE_ACTIVE;

	return gpiod_line_request_set_value(h->rst_req, h->reset_line, v) < 0 ? neg_errno() : 0;
}

static int lx_irq_wait(void *ctx, uint32_t timeout_us)
{
	struct hal_linux *h = ctx;
	struct pollfd p[2] = {{.fd = hal_linux_irq_fd(h), .events = POLLIN},
			      {.fd = h->wake_fd, .events = POLLIN}};
	struct timespec ts = {.tv_sec = timeout_us / 1000000u,
			      .tv_nsec = (long)(timeout_us % 1000000u) * 1000};

	/* Level first: a line already high needs no edge. (A backend that cannot read the
	 * level, e.g. a pipe standing in for the line, simply waits for an edge.) */
	if (gpiod_line_request_get_value(h->irq_req, h->irq_line) == GPIOD_LINE_VALUE_ACTIVE) {
		return 0;
	}
	int n = ppoll(p, h->wake_fd >= 0 ? 2 : 1, &ts, NULL);

	if (n < 0) {
		return errno == EINTR ? -EINTR : neg_errno();
	}
	if (n == 0) {
		return -ETIMEDOUT;
	}
	if (h->wake_fd >= 0 && (p[1].revents & POLLIN)) {
		return -EINTR;
	}
	int ret = hal_linux_irq_ack(h);

	return ret < 0 ? ret : 0;
}

static int lx_time(void *ctx, uint64_t *now_us)
{
	struct timespec ts;

	(void)ctx;
	if (clock_gettime(CLOCK_MONOTONIC, &ts) != 0) {
		return neg_errno();
	}
	*now_us = (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
	return 0;
}

const struct dw1000_hal_ops hal_linux_ops = {
	.spi_transfer = lx_spi,
	.reset_set = lx_reset,
	.irq_wait = lx_irq_wait,
	.time_us = lx_time,
};
