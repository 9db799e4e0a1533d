/* simavr: time the master needs to hand 18 references to the six legs. */
/*
 * Runs build/master.elf in simavr 1.6, answers its SPI like six legs (the
 * real leg_link code), sends it SET_REFS frames over the UART, and times,
 * in simulated cycles, from the frame's last byte to the last chip select
 * going high. It also checks that every leg received exactly the clamped
 * references and that a STATE_REQUEST gets a valid MEASUREMENT back, so it
 * doubles as a smoke test of the AVR image.
 *
 * simavr completes every SPI byte after a fixed 100 us whatever the clock
 * (trap 6), so the simulated time is dominated by that; the real-hardware
 * figure replaces the simulated byte time with 8 SCK periods at 1 MHz and
 * keeps every cycle the firmware spends between bytes (its work and its
 * LL_GAP_US deadlines are simulated exactly).
 * Prints one "key value" per line for tests/test_firmware.py.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <avr_ioport.h>
#include <avr_spi.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>

#include "leg_link.h"
#include "ragno_protocol.h"
#include "rp_crc.h"
#include "rp_parser.h"

#define LEGS RP_NUM_LEGS
#define REAL_SCK_HZ 1000000.0	/* fosc/16, see hal_avr_master.c */
#define SPI_BITS 8.0		/* SCK periods a byte */
#define RUNS 5
#define SIM_WAIT_US 100.0	/* simavr 1.6: every SPI byte (trap 6) */
#define PAPER_BUDGET_US 850	/* the paper's time for 18 references */
/* simavr's UART takes (UBRR + 1) * 8 cycles a bit with U2X (UBRR 16 at
 * 16 MHz) and always counts 11 bits a byte (start, 8, parity, stop): a
 * byte is delivered that long after it is raised. */
#define SIM_UART_UBRR 16u
#define SIM_UART_U2X_CYCLES 8u
#define SIM_UART_BITS 11u
#define SIM_UART_BYTE_CYCLES \
	((SIM_UART_UBRR + 1u) * SIM_UART_U2X_CYCLES * SIM_UART_BITS)
/* Bytes go in this much slower than simavr's UART takes them. */
#define SEND_MARGIN_CYCLES 100u
#define UART '0'		/* USART0: the Bluetooth module */
#define CS_PORT 'C'		/* leg chip selects PC0..PC5 */
#define MISO_IDLE 0xFF		/* no leg selected: MISO pulled up */

/* Simulated waits, us. */
#define BOOT_US 5000
#define QUIET_US 2000		/* clear of the 20 ms periodic exchange */
#define SETTLE_US 15000		/* SET_REFS handed out to every leg */
#define REPLY_US 20000		/* STATE_REQUEST answered */

/* Test values: references REF_BASE_US + REF_STEP_US * servo + run, inside
 * the default limits; leg i answers POT_LEG_STEP * i + joint + 1. */
#define REF_BASE_US 1000
#define REF_STEP_US 60
#define POT_LEG_STEP 100
#define PROBE_SEQ 0x42
#define PROBE_LEG 1		/* the pot checked in the MEASUREMENT */
#define PROBE_JOINT 1
#define U16_SIZE 2

static avr_t *avr;
static avr_irq_t *spi_in;
static int selected = -1;
static ll_slave_t slave[LEGS];
static ll_cmd_t got[LEGS];
static int got_ok[LEGS];
static avr_cycle_count_t first_cs_low, last_cs_high;
static avr_cycle_count_t spi_out_last, spi_gap_sum;
static unsigned spi_bytes, spi_gaps, selects;

static uint8_t uart_out[4096];
static unsigned uart_out_n;

/* What leg `leg` answers for joint `joint`. */
static uint16_t pot_of(int leg, int joint)
{
	return (uint16_t)(POT_LEG_STEP * leg + joint + 1);
}

/* The reference servo `servo` gets in run `run`, as SET_REFS sends it. */
static uint16_t ref_of(int servo, int run)
{
	return (uint16_t)(REF_BASE_US + REF_STEP_US * servo + run);
}

static void reply_of(int leg)
{
	ll_reply_t r;

	r.status = 0;
	for (int j = 0; j < RP_JOINTS_PER_LEG; j++)
		r.pot[j] = pot_of(leg, j);
	ll_pack_reply(&r, ll_slave_tx(&slave[leg]));
}

/* A chip-select pin changed (trap 6: simavr has no slave select). */
static void cs_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	int leg = (int)(intptr_t)param;

	(void)irq;
	if (!value) {
		selected = leg;
		slave[leg].idx = 0;
		reply_of(leg);
		selects++;
		if (!first_cs_low)
			first_cs_low = avr->cycle;
	} else if (selected == leg) {
		got_ok[leg] = slave[leg].idx == LL_SIZE &&
			ll_unpack_cmd(slave[leg].rx, &got[leg]);
		selected = -1;
		last_cs_high = avr->cycle;
	}
}

/* The master shifted a byte out: answer with the selected leg's byte, as
 * the leg's SPDR would have held it. */
static void spi_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	uint8_t out;

	(void)irq;
	(void)param;
	if (spi_bytes && selected >= 0) {
		spi_gap_sum += avr->cycle - spi_out_last;
		spi_gaps++;
	}
	spi_out_last = avr->cycle;
	spi_bytes++;
	if (selected < 0) {
		avr_raise_irq(spi_in, MISO_IDLE);
		return;
	}
	out = slave[selected].idx < LL_SIZE ?
		ll_slave_tx(&slave[selected])[slave[selected].idx] :
		MISO_IDLE;
	ll_slave_byte(&slave[selected], (uint8_t)value);
	avr_raise_irq(spi_in, out);
}

static void uart_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	if (uart_out_n < sizeof(uart_out))
		uart_out[uart_out_n++] = (uint8_t)value;
}

static void run_until(avr_cycle_count_t c)
{
	while (avr->cycle < c) {
		int st = avr_run(avr);

		if (st == cpu_Done || st == cpu_Crashed) {
			fprintf(stderr, "spi_timing: the AVR stopped (%d)\n",
				st);
			exit(2);
		}
	}
}

static avr_cycle_count_t cycles_us(double t_us, double us)
{
	return (avr_cycle_count_t)(t_us * us);
}

static void no_sleep(avr_t *a, avr_cycle_count_t how_long)
{
	(void)a;
	(void)how_long;	/* trap 2: do not throttle to wall time */
}

/* Sends a frame slightly slower than simavr's UART takes bytes, so no
 * backlog builds up in its input FIFO; returns the cycle of the last. */
static avr_cycle_count_t send(avr_irq_t *in, const uint8_t *f, uint8_t n)
{
	avr_cycle_count_t byte = SIM_UART_BYTE_CYCLES + SEND_MARGIN_CYCLES;
	uint8_t i;

	for (i = 0; i < n; i++) {
		run_until(avr->cycle + byte);
		avr_raise_irq(in, f[i]);
	}
	return avr->cycle;
}

/* Loads the image and hooks its SPI, chip selects and UART; returns the
 * UART's input IRQ, exits on failure. */
static avr_irq_t *load(const char *elf, elf_firmware_t *fw)
{
	uint32_t flags = 0;

	memset(fw, 0, sizeof(*fw));
	if (elf_read_firmware(elf, fw) || !fw->mmcu[0]) {
		fprintf(stderr, "spi_timing: cannot read %s (.mmcu?)\n", elf);
		exit(2);
	}
	avr = avr_make_mcu_by_name(fw->mmcu);
	if (!avr)
		exit(2);
	avr_init(avr);
	avr_load_firmware(avr, fw);
	avr->sleep = no_sleep;
	/* trap 1: no wall-clock sleep on empty UART polls */
	avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS(UART), &flags);
	flags &= ~AVR_UART_FLAG_POLL_SLEEP;
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS(UART), &flags);

	spi_in = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0),
					      SPI_IRQ_OUTPUT), spi_hook, 0);
	for (int leg = 0; leg < LEGS; leg++)
		avr_irq_register_notify(
			avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(CS_PORT),
				      leg),
			cs_hook, (void *)(intptr_t)leg);
	avr_irq_register_notify(avr_io_getirq(avr,
		AVR_IOCTL_UART_GETIRQ(UART), UART_IRQ_OUTPUT), uart_hook, 0);
	return avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(UART),
			     UART_IRQ_INPUT);
}

/* Sums over the runs. */
typedef struct {
	double rx_us;		/* last UART byte -> first chip select */
	double dist_us;		/* first chip select -> last one high */
	double cycles;		/* last UART byte -> last chip select high */
	double byte_us;		/* SPI byte period in the last run */
} sums_t;

/* Counts the references a leg did not get exactly (clamped as the master
 * clamps them to the default limits). */
static int wrong_refs(int leg, int run)
{
	int fails = !got_ok[leg];

	for (int j = 0; j < RP_JOINTS_PER_LEG; j++) {
		uint16_t want = ref_of(RP_JOINTS_PER_LEG * leg + j, run);

		if (want < RP_PULSE_MIN_US)
			want = RP_PULSE_MIN_US;
		if (want > RP_PULSE_MAX_US)
			want = RP_PULSE_MAX_US;
		if (got[leg].ref[j] != want)
			fails++;
	}
	return fails;
}

/* One SET_REFS through the image, timed; returns the failed checks. */
static int time_run(avr_irq_t *uart_in, int run, double us, sums_t *sum)
{
	uint8_t frame[RP_MAX_FRAME];
	uint8_t *pulses = frame + RP_OFF_PAYLOAD + RP_SET_REFS_PULSES_US_OFF;
	avr_cycle_count_t t_rx;
	int fails = 0;

	for (int j = 0; j < RP_NUM_SERVOS; j++)
		rp_put_u16(pulses + U16_SIZE * j, ref_of(j, run));
	memset(frame + RP_OFF_PAYLOAD + RP_SET_REFS_MODES_OFF, 0,
	       RP_NUM_LEGS);
	rp_frame_seal(frame, RP_T_SET_REFS, (uint8_t)run);
	run_until(avr->cycle + cycles_us(QUIET_US, us));
	memset(got_ok, 0, sizeof(got_ok));
	first_cs_low = last_cs_high = 0;
	spi_bytes = spi_gaps = selects = 0;
	spi_gap_sum = 0;
	t_rx = send(uart_in, frame, RP_SIZE_SET_REFS);
	run_until(t_rx + cycles_us(SETTLE_US, us));
	for (int leg = 0; leg < LEGS; leg++)
		fails += wrong_refs(leg, run);
	if (selects != LEGS || !first_cs_low) {
		fprintf(stderr, "spi_timing: %u selects in run %d\n",
			selects, run);
		return fails + 1;
	}
	sum->rx_us += (double)(first_cs_low - t_rx -
			       SIM_UART_BYTE_CYCLES) / us;
	sum->dist_us += (double)(last_cs_high - first_cs_low) / us;
	sum->cycles += (double)(last_cs_high - t_rx);
	return fails;
}

/* STATE_REQUEST -> a valid MEASUREMENT carrying the legs' readings; returns
 * the failed checks. */
static int check_measurement(avr_irq_t *uart_in, double us)
{
	uint8_t frame[RP_MAX_FRAME];
	const uint8_t *m = uart_out;
	const uint8_t *pots = m + RP_OFF_PAYLOAD + RP_MEASUREMENT_POTS_OFF;
	int probe = RP_JOINTS_PER_LEG * PROBE_LEG + PROBE_JOINT;

	uart_out_n = 0;
	rp_frame_seal(frame, RP_T_STATE_REQUEST, PROBE_SEQ);
	send(uart_in, frame, RP_SIZE_STATE_REQUEST);
	run_until(avr->cycle + cycles_us(REPLY_US, us));
	if (uart_out_n < RP_SIZE_MEASUREMENT || m[0] != RP_SYNC0 ||
	    m[RP_OFF_TYPE] != RP_T_MEASUREMENT ||
	    m[RP_OFF_SEQ] != PROBE_SEQ ||
	    rp_crc16(m + RP_OFF_TYPE,
		     RP_SIZE_MEASUREMENT - RP_OFF_TYPE - RP_CRC_SIZE) !=
	    rp_get_u16(m + RP_SIZE_MEASUREMENT - RP_CRC_SIZE) ||
	    rp_get_u16(pots + U16_SIZE * probe) !=
	    pot_of(PROBE_LEG, PROBE_JOINT)) {
		fprintf(stderr, "spi_timing: no valid MEASUREMENT (%u B)\n",
			uart_out_n);
		return 1;
	}
	return 0;
}

/* Real hardware: SPIF comes 8 SCK periods after the SPDR write where
 * simavr takes SIM_WAIT_US. Every other cycle in the simulated time (the
 * work between bytes, the LL_GAP_US deadlines, the chip selects) is the
 * firmware's own and the same on the chip. */
static void report(const elf_firmware_t *fw, const sums_t *sum, double us,
		   int fails)
{
	double sim_rx_us = sum->rx_us / RUNS;
	double sim_dist_us = sum->dist_us / RUNS;
	double cycles_dist = sum->cycles / RUNS;
	double cpu_us = sim_dist_us - LEGS * LL_SIZE * SIM_WAIT_US;
	double real_us = cpu_us +
		LEGS * LL_SIZE * (SPI_BITS * 1e6 / REAL_SCK_HZ);

	printf("mcu %s\n", fw->mmcu);
	printf("f_cpu_hz %u\n", (unsigned)avr->frequency);
	printf("spi_bytes_per_cycle %u\n", (unsigned)(LEGS * LL_SIZE));
	printf("sim_byte_period_us %.1f\n", sum->byte_us);
	printf("rx_to_first_cs_us %.1f\n", sim_rx_us);
	printf("sim_distribution_us %.1f\n", sim_dist_us);
	printf("sim_total_us %.1f\n", cycles_dist / us -
	       SIM_UART_BYTE_CYCLES / us);
	printf("sim_total_cycles %.0f\n", cycles_dist - SIM_UART_BYTE_CYCLES);
	printf("cpu_only_us %.1f\n", cpu_us);
	printf("real_distribution_us %.1f\n", real_us);
	printf("real_total_us %.1f\n", real_us + sim_rx_us);
	printf("paper_budget_us %d\n", PAPER_BUDGET_US);
	printf("checks_failed %d\n", fails);
}

int main(int argc, char **argv)
{
	elf_firmware_t fw;
	avr_irq_t *uart_in;
	sums_t sum = { 0, 0, 0, 0 };
	double us;
	int fails = 0;

	if (argc < 2) {
		fprintf(stderr, "usage: spi_timing build/master.elf\n");
		return 2;
	}
	uart_in = load(argv[1], &fw);
	us = avr->frequency / 1e6;
	run_until(cycles_us(BOOT_US, us));
	for (int run = 0; run < RUNS; run++)
		fails += time_run(uart_in, run, us, &sum);
	sum.byte_us = spi_gaps ? (double)spi_gap_sum / spi_gaps / us : 0;
	fails += check_measurement(uart_in, us);
	report(&fw, &sum, us, fails);
	return fails ? 1 : 0;
}
