/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file dw1000_model.h
 * @brief A register-level DW1000: the chip the firmware talks to in simulation.
 *
 * It decodes SPI transactions exactly as the chip does (User Manual §2.2.1.2), stores the
 * register map of firmware/dw1000/dw1000_regs.h and enforces its access rules: a write to a
 * read-only or undocumented byte is ignored and counted as a violation, SYS_STATUS bits clear
 * when written with 1, volatile registers are computed on read. It models:
 *
 * - reset and clocks: RSTn low holds everything at reset values; after release the chip is in
 *   INIT on the 19.2 MHz XTI clock, then IDLE with the PLL locked (CPLOCK). SPI above 3 MHz
 *   while the system clock is not the locked PLL reads garbage and loses writes;
 * - OTP (LDOTUNE, crystal trim, ids), OTP reads (reliable only on XTI), LDO_KICK, and the LDE
 *   microcode load sequence (PMSC_CTRL0 0x0301, LDELOAD, >= 150 us, 0x0200) — without it every
 *   reception reports LDEERR;
 * - SYS_TIME at 63.8976 GHz in 512-tick steps, 40-bit wrap, from a crystal with its own offset
 *   (ppm) and a slow sinusoidal drift; the carrier integrator a receiver reads matches the
 *   offset between the two crystals;
 * - TX: immediate or delayed (DX_TIME low 9 bits ignored; HPDWARN when the time is more than
 *   half a period away, TXPUTE when too close to power up), TX_STAMP = RMARKER + TX_ANTD, the
 *   physical antenna delay applied to the air, FCS appended, WAIT4RESP;
 * - RX: preamble acquisition, collisions (a second frame within the capture margin corrupts
 *   the first), RX_STAMP = arrival + physical RX delay - LDE_RXANTD + the APS011 level bias,
 *   RX_FINFO / RX_FQUAL / FP_AMPL consistent with the received power (User Manual §4.7),
 *   frame wait timeout, receiver tuning checked against the frame's settings;
 * - an IRQ line, active high and level-held: (SYS_STATUS & SYS_MASK) != 0;
 * - faults: brownout (all registers back to reset values, silently), spurious RX errors,
 *   forced late delayed TX. After any RX error the receiver stays deaf ("wedged") until the
 *   host soft-resets it, so a driver that forgets the RX reset loses the link in simulation.
 *
 * The model owns no thread; it schedules its own events (TX start/end, RX timeouts) on the
 * shared struct sim_sched and reports IRQ level changes through a callback.
 */
#ifndef DW1000_MODEL_H
#define DW1000_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "dw1000_regs.h"
#include "sim_air.h"
#include "sim_sched.h"

#ifdef __cplusplus
extern "C" {
#endif

struct sim_channel;

/** Physical properties of one chip and its board. */
struct dw1000_model_params {
	double ppm;                     /**< crystal offset, parts per million */
	double drift_ppm;               /**< amplitude of the slow drift around it */
	double drift_period_s;          /**< its period */
	double drift_phase;             /**< its phase [rad] */
	double tx_antenna_ps;           /**< true TX antenna delay */
	double rx_antenna_ps;           /**< true RX antenna delay */
	uint32_t otp[DW1000_OTP_WORDS]; /**< OTP contents (all zero = blank) */
	double init_us;                 /**< reset release -> IDLE */
	double pll_lock_us;             /**< IDLE -> CPLOCK */
	double tx_startup_us;           /**< TXSTRT -> first preamble symbol */
	double min_acq_symbols;         /**< preamble symbols needed to acquire */
	double car_noise_ppm;           /**< carrier-integrator noise (0 = exact) */
	uint64_t seed;
};

/** Fault knobs; set them at any time. */
struct dw1000_model_faults {
	uint32_t late_tx;        /**< the next N delayed TX requests are treated as late */
	double rx_error_prob;    /**< per good reception: turn it into a random RX error */
	double rx_error_rate_hz; /**< spurious RX errors while the receiver listens */
};

struct dw1000_model_stats {
	uint64_t spi_transfers;
	uint64_t violations;    /**< RO/undocumented writes, undocumented reads, bad commands */
	uint64_t garbage_reads; /**< fast SPI before PLL lock */
	uint64_t tx_frames;
	uint64_t tx_late; /**< HPDWARN / TXPUTE */
	uint64_t rx_good;
	uint64_t rx_errors;   /**< errors reported (collision, injected, mistuned...) */
	uint64_t rx_injected; /**< of which injected */
	uint64_t rx_timeouts;
	uint64_t rx_missed_wedged; /**< frames not heard because the receiver was not reset */
	uint64_t collisions;       /**< receptions corrupted by an overlapping frame */
	uint64_t lde_loads;
	uint64_t resets; /**< hard resets, soft resets and brownouts */
};

/** In-flight frames a receiver can hear at once. */
#define DW1000_MODEL_INFLIGHT 16

struct dw1000_model_inflight {
	bool used;
	bool ended;
	uint64_t gen;
	struct sim_arrival a;
};

/** Transceiver activity. */
enum dw1000_model_act {
	DW1000_MODEL_IDLE,
	DW1000_MODEL_TX_PENDING,
	DW1000_MODEL_TX,
	DW1000_MODEL_RX,
};

/** One simulated chip. Fields ordered by size (no padding holes). */
struct dw1000_model {
	struct dw1000_model_params p;
	struct sim_sched *sched;
	struct sim_channel *air;
	void (*irq_fn)(void *obj, bool level, int64_t t_ps);
	void *irq_obj;
	uint8_t *mem[DW1000_REG_COUNT];
	uint8_t *mem_block;
	struct sim_tx tx;
	struct dw1000_model_inflight inflight[DW1000_MODEL_INFLIGHT];
	struct sim_rng rng;
	struct dw1000_model_faults fault;
	struct dw1000_model_stats stats;

	/* power and clocks */
	int64_t t_release_ps; /**< last reset release (or brownout) */
	int64_t t_zero_ps;    /**< SYS_TIME counter was 0 here */
	int64_t lde_load_ps;
	/* transceiver */
	uint64_t gen; /**< bumps on every TRXOFF / state change: stale events drop */
	uint64_t tx_stamp;
	uint64_t tx_raw;
	uint64_t frame_seq;
	enum dw1000_model_act act;
	int node;
	int rx_locked; /**< in-flight index being received, or -1 */
	bool reset_held;
	bool cplock_reported;
	bool lde_loaded;
	bool lde_loading;
	bool tx_wait4resp;
	bool rx_wedged;
	bool rx_corrupt;
	bool irq_level;
	char last_violation[96];
};

/** @brief Sensible physical parameters: 0 ppm, 16436-tick antenna delays, programmed OTP. */
void dw1000_model_params_default(struct dw1000_model_params *p);

/**
 * @brief Create the chip (allocates its register memory), powered and held in reset until
 *        the host releases RSTn. @p air may be NULL (no radio: register tests).
 * @retval 0 / -ENOMEM
 */
__attribute__((warn_unused_result)) int dw1000_model_init(struct dw1000_model *m,
							  const struct dw1000_model_params *p,
							  struct sim_sched *sched,
							  struct sim_channel *air, int node);
void dw1000_model_free(struct dw1000_model *m);

/** @brief Where IRQ level changes go (the simulated host's GPIO). */
void dw1000_model_set_irq(struct dw1000_model *m, void (*fn)(void *obj, bool level, int64_t t_ps),
			  void *obj);

/**
 * @brief One SPI transaction at time @p t_ps and clock @p speed_hz: @p hdr then @p len data
 *        octets from @p tx (write) or into @p rx (read).
 * @retval 0 always (the chip has no way to refuse; bad accesses are counted)
 */
int dw1000_model_spi(struct dw1000_model *m, int64_t t_ps, uint32_t speed_hz, const uint8_t *hdr,
		     size_t hdr_len, const uint8_t *tx, uint8_t *rx, size_t len);

/** @brief Drive (true) or release (false) RSTn. */
void dw1000_model_reset_line(struct dw1000_model *m, int64_t t_ps, bool asserted);

/** @brief Level of the IRQ pin (true = high). */
bool dw1000_model_irq(const struct dw1000_model *m);

/** @brief A brownout: every register silently back to its reset value, chip restarts. */
void dw1000_model_brownout(struct dw1000_model *m, int64_t t_ps);

/** @brief The chip's unwrapped tick count at @p t_ps (ticks since the counter was zero). */
double dw1000_model_ticks(const struct dw1000_model *m, int64_t t_ps);

/** @brief Crystal offset at @p t_ps [ppm]. */
double dw1000_model_ppm(const struct dw1000_model *m, int64_t t_ps);

/** @brief Called by the channel when a frame's preamble reaches this chip's antenna. */
void dw1000_model_arrival(struct dw1000_model *m, const struct sim_arrival *a);

/** @brief Register bytes of row @p r (tests). */
const uint8_t *dw1000_model_reg(const struct dw1000_model *m, enum dw1000_reg r);

#ifdef __cplusplus
}
#endif
#endif /* DW1000_MODEL_H */
