/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file dw1000.h
 * @brief DW1000 driver over a four-operation HAL (SPI, reset line, IRQ wait, time).
 *
 * The driver owns no thread, no buffer it allocates and no global state: everything is in
 * struct dw1000, which the caller embeds. It talks to the chip only through
 * struct dw1000_hal_ops, so the same code runs over Linux spidev + libgpiod
 * (firmware/hal/linux/) and over the register-level model (hw/sim/).
 *
 * Error contract: every function returns 0 or a negative errno. Any failed SPI transfer is
 * -EIO from the function that issued it, and no partially read timestamp or frame is ever
 * returned: a caller that gets -EIO has no range to compute.
 *
 * Threading: not thread-safe; call from the event loop only. Functions marked "may sleep" wait
 * through the HAL (irq_wait used as a timed sleep while SYS_MASK is 0) and are meant for
 * bring-up and recovery, not for the ranging hot path.
 */
#ifndef DW1000_H
#define DW1000_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "dw1000_regs.h"
#include "dw1000_tune.h"

#ifdef __cplusplus
extern "C" {
#endif

#define DW1000_WUR __attribute__((warn_unused_result))

/**
 * The hardware seam. Every operation returns 0 or a negative errno; @p ctx is the backend's.
 */
struct dw1000_hal_ops {
	/**
	 * One SPI transaction with chip select held throughout: @p hdr_len header octets sent,
	 * then @p len data octets, sent from @p tx (a write) or received into @p rx (a read);
	 * exactly one of @p tx and @p rx is non-NULL. Mode 0, 8-bit words, @p speed_hz clock.
	 */
	int (*spi_transfer)(void *ctx, uint32_t speed_hz, const uint8_t *hdr, size_t hdr_len,
			    const uint8_t *tx, uint8_t *rx, size_t len);
	/**
	 * The RSTn line. @p asserted true: drive it low. false: release it (high impedance,
	 * open drain). The DW1000's RSTn must never be driven high (DW1000 Datasheet, RSTn pin).
	 */
	int (*reset_set)(void *ctx, bool asserted);
	/**
	 * Wait until the IRQ line is asserted (active high, level-held) or @p timeout_us passes.
	 * Returns 0 at once when the line is already high. 0 = asserted, -ETIMEDOUT = timeout,
	 * -EINTR = woken by the backend for another reason (e.g. a signal).
	 */
	int (*irq_wait)(void *ctx, uint32_t timeout_us);
	/** Monotonic time [us]. */
	int (*time_us)(void *ctx, uint64_t *now_us);
};

/** Device configuration: radio settings plus this device's identity and calibration. */
struct dw1000_config {
	struct dw1000_radio radio;
	uint16_t pan_id;
	uint16_t short_addr;
	uint16_t tx_antenna_delay; /**< [ticks], added by the chip to TX timestamps */
	uint16_t rx_antenna_delay; /**< [ticks], subtracted by the chip from RX timestamps */
	uint32_t spi_slow_hz;      /**< SPI clock until the PLL locks, <= 3 MHz (0 = 2 MHz) */
	uint32_t spi_fast_hz;      /**< SPI clock afterwards, <= 20 MHz (0 = 20 MHz) */
};

/** Counters the driver keeps (never reset by the driver). */
struct dw1000_stats {
	uint32_t inits;       /**< completed bring-ups */
	uint32_t spi_errors;  /**< HAL SPI failures */
	uint32_t rx_frames;   /**< good frames */
	uint32_t rx_errors;   /**< PHE, FCE, RFSL, SFDTO, LDEERR, AFFREJ events */
	uint32_t rx_timeouts; /**< RXRFTO, RXPTO */
	uint32_t rx_resets;   /**< receiver soft resets */
	uint32_t tx_frames;   /**< frames sent (TXFRS) */
	uint32_t tx_late;     /**< delayed TX refused late (HPDWARN / TXPUTE) */
	uint32_t health_checks;
	uint32_t health_resets_seen; /**< health checks that found the chip reset */
};

/** Driver state. Embed it; initialize with dw1000_init(). */
struct dw1000 {
	const struct dw1000_hal_ops *ops;
	void *ctx;
	struct dw1000_config cfg;
	struct dw1000_tuning tune;
	uint32_t spi_hz;   /**< clock used for the next transfer */
	uint32_t sys_cfg;  /**< last SYS_CFG written */
	uint32_t sys_mask; /**< SYS_MASK written at the end of bring-up */
	uint16_t rx_fwto;  /**< last RX_FWTO written */
	uint8_t xtal_trim; /**< crystal trim in use (OTP or mid-range) */
	bool otp_ldotune;  /**< LDOTUNE came from OTP */
	bool up;           /**< bring-up completed and not since found reset */
	struct dw1000_stats stats;
};

/** What dw1000_poll() found. */
enum dw1000_event_type {
	DW1000_EV_NONE = 0,   /**< IRQ line low: nothing pending */
	DW1000_EV_TX_DONE,    /**< frame sent; tx_ts valid */
	DW1000_EV_RX_FRAME,   /**< good frame; frame, len, rx valid */
	DW1000_EV_RX_TIMEOUT, /**< frame wait / preamble timeout; receiver reset and off */
	DW1000_EV_RX_ERROR,   /**< PHE, FCE, RFSL, SFDTO, LDEERR; receiver reset and off */
};

/** Receive diagnostics of one frame (User Manual §4.7). */
struct dw1000_rx_info {
	uint64_t rx_ts;         /**< RX_STAMP: RMARKER at the antenna [ticks, 40-bit] */
	float rx_power_dbm;     /**< §4.7.2 estimated receive level */
	float fp_power_dbm;     /**< §4.7.1 first-path power */
	float clock_offset_ppm; /**< remote clock - local clock, from the carrier integrator */
	uint16_t rxpacc;        /**< preamble accumulation count */
};

#define DW1000_MAX_FRAME 125u /**< payload octets of a standard frame (127 minus the FCS) */

struct dw1000_event {
	enum dw1000_event_type type;
	uint64_t status; /**< SYS_STATUS as read */
	uint64_t tx_ts;  /**< DW1000_EV_TX_DONE: TX_STAMP [ticks] */
	struct dw1000_rx_info rx;
	uint16_t len; /**< DW1000_EV_RX_FRAME: octets in frame, FCS excluded */
	uint8_t frame[DW1000_MAX_FRAME];
};

/** A transmission request. */
struct dw1000_tx {
	const uint8_t *frame;   /**< MAC frame without FCS (the chip appends it) */
	size_t len;             /**< 1 .. DW1000_MAX_FRAME */
	bool delayed;           /**< send at dx_time instead of now */
	uint64_t dx_time;       /**< delayed: RMARKER time [ticks]; the low 9 bits are ignored */
	bool wait_resp;         /**< turn the receiver on after the frame (WAIT4RESP) */
	uint32_t rx_timeout_us; /**< with wait_resp: frame wait timeout, 0 = none */
};

/**
 * @brief Full bring-up: hard reset (RSTn low, then released), device id at <= 3 MHz, clocks
 *        forced to XTI, LDOTUNE and crystal trim from OTP (defaults when blank), LDE microcode
 *        load, PLL lock, device id again at the fast clock, radio tuning, antenna delays,
 *        interrupt mask. May sleep (~7 ms). Call again to recover after a reset.
 *        @p d must be zeroed before its first dw1000_init(); its statistics survive later
 *        calls.
 * @retval 0 success
 * @retval -EINVAL bad configuration
 * @retval -EIO SPI failure
 * @retval -ENODEV the device id is not 0xDECA0130 (at either SPI speed)
 * @retval -ETIMEDOUT the PLL did not lock
 */
DW1000_WUR int dw1000_init(struct dw1000 *d, const struct dw1000_hal_ops *ops, void *ctx,
			   const struct dw1000_config *cfg);

/** @name Register access through the table (asserts on a length or access violation). */
/** @{ */
DW1000_WUR int dw1000_read(struct dw1000 *d, enum dw1000_reg r, uint16_t off, uint8_t *buf,
			   size_t len);
DW1000_WUR int dw1000_write(struct dw1000 *d, enum dw1000_reg r, uint16_t off, const uint8_t *buf,
			    size_t len);
/** Read a whole register of up to 8 octets, little-endian. */
DW1000_WUR int dw1000_read_reg(struct dw1000 *d, enum dw1000_reg r, uint64_t *val);
/** Write a whole register of up to 8 octets, little-endian. */
DW1000_WUR int dw1000_write_reg(struct dw1000 *d, enum dw1000_reg r, uint64_t val);
/** @} */

/**
 * @brief Read one word of OTP memory (User Manual §6.3.3). Needs the system clock on XTI.
 * @retval 0 / -EIO
 */
DW1000_WUR int dw1000_otp_read(struct dw1000 *d, uint16_t addr, uint32_t *val);

/**
 * @brief Transmit a frame now or at a given time.
 *
 * Delayed: the chip sends the RMARKER at dx_time with its low 9 bits cleared; @p expected_ts
 * receives that time plus the TX antenna delay, which is what TX_STAMP will read. Right after
 * starting, SYS_STATUS is checked for HPDWARN (the time is more than half a counter period
 * away, i.e. already past) and TXPUTE (too close to power up the transmitter); either cancels
 * the transmission (TRXOFF) and returns -ETIME.
 * @param[out] expected_ts may be NULL; set only for delayed transmissions
 * @retval 0 started
 * @retval -ETIME delayed time missed; nothing sent, transceiver off
 * @retval -EINVAL bad length
 * @retval -EIO SPI failure
 */
DW1000_WUR int dw1000_tx(struct dw1000 *d, const struct dw1000_tx *tx, uint64_t *expected_ts);

/** @brief Turn the receiver on now, with a frame wait timeout (0 = none). @retval 0 / -EIO */
DW1000_WUR int dw1000_rx_enable(struct dw1000 *d, uint32_t timeout_us);

/** @brief Force the transceiver off and clear pending TX/RX events. @retval 0 / -EIO */
DW1000_WUR int dw1000_trx_off(struct dw1000 *d);

/**
 * @brief Soft-reset the receiver (PMSC_CTRL0 SOFTRESET RX bit low, then high), as needed
 *        after every RX error and timeout so the receiver and LDE never wedge.
 * @retval 0 / -EIO
 */
DW1000_WUR int dw1000_rx_reset(struct dw1000 *d);

/**
 * @brief Take one pending event from SYS_STATUS. Call until DW1000_EV_NONE: the IRQ line is
 *        level-held and drops only when every masked event bit has been cleared (by writing 1).
 *        RX errors and timeouts are handled here (receiver off and reset) before they are
 *        returned; the caller decides whether to re-enable it.
 * @retval 0 @p ev filled (possibly DW1000_EV_NONE)
 * @retval -EIO SPI failure (the event, if any, is still pending)
 */
DW1000_WUR int dw1000_poll(struct dw1000 *d, struct dw1000_event *ev);

/** @brief Read SYS_TIME (512-tick resolution) [ticks]. @retval 0 / -EIO */
DW1000_WUR int dw1000_sys_time(struct dw1000 *d, uint64_t *ticks);

/**
 * @brief Check that the chip still holds our configuration. A brownout or a glitch on RSTn
 *        silently returns every register to its reset value; this reads the device id and
 *        registers whose reset values differ from ours (PANADR, SYS_MASK, SYS_CFG).
 * @param[out] reset_seen true when the chip must be re-initialized (dw1000_init())
 * @retval 0 / -EIO
 */
DW1000_WUR int dw1000_health_check(struct dw1000 *d, bool *reset_seen);

/**
 * @brief RX level and first-path power from raw diagnostics (User Manual §4.7.1, §4.7.2):
 *        P = 10 log10(C * 2^17 / N^2) - A, FP = 10 log10((F1^2 + F2^2 + F3^2) / N^2) - A,
 *        A = 113.77 (16 MHz PRF) or 121.74 (64 MHz PRF).
 */
void dw1000_rx_power(uint8_t prf_mhz, uint16_t cir_pwr, uint16_t fp1, uint16_t fp2, uint16_t fp3,
		     uint16_t rxpacc, float *rx_dbm, float *fp_dbm);

/**
 * @brief Clock offset from the carrier integrator (User Manual §7.2.40.11): offset [Hz] =
 *        car_int * 998.4e6 / 2 / N / 2^17 with N = 1024 (8192 at 110 kb/s); ppm = -offset / fc.
 *        Positive: the remote transmitter's clock runs faster than ours.
 */
float dw1000_car_int_ppm(int32_t car_int, uint8_t channel, uint16_t data_rate_kbps);

#ifdef __cplusplus
}
#endif
#endif /* DW1000_H */
