/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file hal_linux.h
 * @brief The DW1000 HAL on Linux: spidev for SPI, libgpiod v2 for the IRQ and RSTn lines.
 *
 * SPI: one SPI_IOC_MESSAGE(2) per DW1000 transaction (header, then data, chip select held),
 * mode 0, 8-bit words, the clock set per transfer (speed_hz), so the driver switches between
 * its slow and fast clocks without another ioctl (Linux spi/spidev: the per-transfer speed
 * overrides the device default).
 *
 * IRQ: requested as an input with rising-edge detection. The line request's file descriptor
 * becomes readable on an edge, so the program's event loop poll()s it alongside its signalfd
 * and sockets (hal_linux_irq_fd()). The DW1000's IRQ is level-held; the driver drains
 * SYS_STATUS until IRQS reads 0, after which the next event is a new rising edge: nothing is
 * lost between the last read and the next poll().
 *
 * RSTn: requested as an open-drain output holding the logical value 1, which on an open-drain
 * line is high impedance: the DW1000's own pull-up keeps it high. Asserting writes 0 (pulls it
 * low); releasing writes 1 (lets go). The line is never driven high (DW1000 Datasheet, RSTn).
 *
 * Ownership: struct hal_linux owns the spidev fd, the chip and both line requests from
 * hal_linux_open() to hal_linux_close(). Not thread-safe; event loop only.
 */
#ifndef HAL_LINUX_H
#define HAL_LINUX_H

#include <stdbool.h>
#include <stdint.h>

#include "dw1000.h"

#ifdef __cplusplus
extern "C" {
#endif

struct gpiod_chip;
struct gpiod_line_request;
struct gpiod_edge_event_buffer;

struct hal_linux_config {
	const char *spi_device; /**< e.g. "/dev/spidev0.0" */
	const char *gpio_chip;  /**< e.g. "/dev/gpiochip0" */
	unsigned irq_line;      /**< line offset on the chip */
	unsigned reset_line;
	const char *consumer; /**< label shown by gpioinfo, e.g. "lodestone-tag" */
};

struct hal_linux {
	int spi_fd;
	struct gpiod_chip *chip;
	struct gpiod_line_request *irq_req;
	struct gpiod_line_request *rst_req;
	struct gpiod_edge_event_buffer *events;
	unsigned irq_line;
	unsigned reset_line;
	int wake_fd;    /**< if >= 0, irq_wait() returns -EINTR when it becomes readable */
	uint64_t edges; /**< rising edges seen */
	uint64_t spi_transfers;
};

/**
 * @brief Open spidev (mode 0, 8 bits, 20 MHz maximum) and request the two lines.
 * @retval 0 success
 * @retval -errno from open(), the spidev ioctls or libgpiod (e.g. -ENOENT, -EACCES, -EBUSY)
 */
__attribute__((warn_unused_result)) int hal_linux_open(struct hal_linux *h,
						       const struct hal_linux_config *c);

/** @brief Release everything hal_linux_open() acquired (RSTn released first). */
void hal_linux_close(struct hal_linux *h);

/** @brief The fd that becomes readable on an IRQ rising edge (for the program's poll()). */
int hal_linux_irq_fd(const struct hal_linux *h);

/**
 * @brief Consume the edge events waiting on the IRQ fd without blocking.
 * @return number of events consumed (>= 0), or -errno
 */
int hal_linux_irq_ack(struct hal_linux *h);

/** The HAL operations; ctx is a struct hal_linux. */
extern const struct dw1000_hal_ops hal_linux_ops;

#ifdef __cplusplus
}
#endif
#endif /* HAL_LINUX_H */
