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
#include "avr_ioport.h"
#include "avr_spi.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "leg_link.h"
#include "ragno_protocol.h"
#include "rp_crc.h"
#include "rp_parser.h"

#define LEGS RP_NUM_LEGS
#define REAL_SCK_HZ 1000000.0	/* fosc/16, see hal_avr_master.c */
#define RUNS 5
#define SIM_WAIT_US 100.0	/* simavr 1.6: every SPI byte (trap 6) */
/* simavr's UART takes (UBRR + 1) * 8 cycles a bit with U2X (UBRR 16 at
 * 16 MHz) and always counts 11 bits a byte (start, 8, parity, stop): a
 * byte is delivered that long after it is raised. */
#define SIM_UART_BYTE_CYCLES (17u * 8u * 11u)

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

static void reply_of(int leg)
{
	ll_reply_t r;

	r.status = 0;
	r.pot[0] = (uint16_t)(100 * leg + 1);
	r.pot[1] = (uint16_t)(100 * leg + 2);
	r.pot[2] = (uint16_t)(100 * leg + 3);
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
		avr_raise_irq(spi_in, 0xFF);
		return;
	}
	out = slave[selected].idx < LL_SIZE ?
		ll_slave_tx(&slave[selected])[slave[selected].idx] : 0xFF;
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

static void no_sleep(avr_t *a, avr_cycle_count_t how_long)
{
	(void)a;
	(void)how_long;	/* trap 2: do not throttle to wall time */
}

/* Sends a frame slightly slower than simavr's UART takes bytes, so no
 * backlog builds up in its input FIFO; returns the cycle of the last. */
static avr_cycle_count_t send(avr_irq_t *in, const uint8_t *f, uint8_t n)
{
	avr_cycle_count_t byte = SIM_UART_BYTE_CYCLES + 100u;
	uint8_t i;

	for (i = 0; i < n; i++) {
		run_until(avr->cycle + byte);
		avr_raise_irq(in, f[i]);
	}
	return avr->cycle;
}

int main(int argc, char **argv)
{
	elf_firmware_t fw;
	avr_irq_t *uart_in;
	uint8_t frame[RP_MAX_FRAME];
	uint32_t flags = 0;
	double us, sim_dist_us = 0, sim_rx_us = 0, cycles_dist = 0;
	double sim_byte_us, real_us = 0, cpu_us;
	int run, leg, j, fails = 0;

	if (argc < 2) {
		fprintf(stderr, "usage: spi_timing build/master.elf\n");
		return 2;
	}
	memset(&fw, 0, sizeof(fw));
	if (elf_read_firmware(argv[1], &fw) || !fw.mmcu[0]) {
		fprintf(stderr, "spi_timing: cannot read %s (.mmcu?)\n",
			argv[1]);
		return 2;
	}
	avr = avr_make_mcu_by_name(fw.mmcu);
	if (!avr)
		return 2;
	avr_init(avr);
	avr_load_firmware(avr, &fw);
	avr->sleep = no_sleep;
	us = avr->frequency / 1e6;
	/* trap 1: no wall-clock sleep on empty UART polls */
	avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
	flags &= ~AVR_UART_FLAG_POLL_SLEEP;
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);

	spi_in = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0),
					      SPI_IRQ_OUTPUT), spi_hook, 0);
	for (leg = 0; leg < LEGS; leg++)
		avr_irq_register_notify(
			avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), leg),
			cs_hook, (void *)(intptr_t)leg);
	uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'),
				UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'),
					      UART_IRQ_OUTPUT), uart_hook, 0);

	run_until((avr_cycle_count_t)(5000 * us));	/* boot */
	for (run = 0; run < RUNS; run++) {
		avr_cycle_count_t t_rx;

		for (j = 0; j < RP_NUM_SERVOS; j++)
			rp_put_u16(frame + RP_OFF_PAYLOAD + 2 * j,
				   (uint16_t)(1000 + 60 * j + run));
		memset(frame + RP_OFF_PAYLOAD + RP_SET_REFS_MODES_OFF, 0,
		       RP_NUM_LEGS);
		rp_frame_seal(frame, RP_T_SET_REFS, (uint8_t)run);
		/* stay clear of the 20 ms periodic exchange */
		run_until(avr->cycle + (avr_cycle_count_t)(2000 * us));
		memset(got_ok, 0, sizeof(got_ok));
		first_cs_low = last_cs_high = 0;
		spi_bytes = spi_gaps = selects = 0;
		spi_gap_sum = 0;
		t_rx = send(uart_in, frame, RP_SIZE_SET_REFS);
		run_until(t_rx + (avr_cycle_count_t)(15000 * us));
		for (leg = 0; leg < LEGS; leg++) {
			if (!got_ok[leg])
				fails++;
			for (j = 0; j < 3; j++) {
				uint16_t want = (uint16_t)(1000 + run +
						60 * (3 * leg + j));
				if (want < RP_PULSE_MIN_US)
					want = RP_PULSE_MIN_US;
				if (want > RP_PULSE_MAX_US)
					want = RP_PULSE_MAX_US;
				if (got[leg].ref[j] != want)
					fails++;
			}
		}
		if (selects != LEGS || !first_cs_low) {
			fprintf(stderr, "spi_timing: %u selects in run %d\n",
				selects, run);
			fails++;
			continue;
		}
		sim_rx_us += (double)(first_cs_low - t_rx -
				      SIM_UART_BYTE_CYCLES) / us;
		sim_dist_us += (double)(last_cs_high - first_cs_low) / us;
		cycles_dist += (double)(last_cs_high - t_rx);
	}
	sim_rx_us /= RUNS;
	sim_dist_us /= RUNS;
	cycles_dist /= RUNS;
	sim_byte_us = spi_gaps ? (double)spi_gap_sum / spi_gaps / us : 0;

	/* STATE_REQUEST -> MEASUREMENT through the real image */
	uart_out_n = 0;
	rp_frame_seal(frame, RP_T_STATE_REQUEST, 0x42);
	send(uart_in, frame, RP_SIZE_STATE_REQUEST);
	run_until(avr->cycle + (avr_cycle_count_t)(20000 * us));
	if (uart_out_n < RP_SIZE_MEASUREMENT || uart_out[0] != RP_SYNC0 ||
	    uart_out[RP_OFF_TYPE] != RP_T_MEASUREMENT ||
	    uart_out[RP_OFF_SEQ] != 0x42 ||
	    rp_crc16(uart_out + 2, RP_SIZE_MEASUREMENT - 4) !=
	    rp_get_u16(uart_out + RP_SIZE_MEASUREMENT - 2) ||
	    rp_get_u16(uart_out + RP_OFF_PAYLOAD + 2 * 4) != 102) {
		fprintf(stderr, "spi_timing: no valid MEASUREMENT (%u B)\n",
			uart_out_n);
		fails++;
	}

	/* Real hardware: SPIF comes 8 SCK periods after the SPDR write
	 * where simavr takes SIM_WAIT_US. Every other cycle in the simulated
	 * time (the work between bytes, the LL_GAP_US deadlines, the chip
	 * selects) is the firmware's own and the same on the chip. */
	cpu_us = sim_dist_us - LEGS * LL_SIZE * SIM_WAIT_US;
	real_us = cpu_us + LEGS * LL_SIZE * (8.0 * 1e6 / REAL_SCK_HZ);
	printf("mcu %s\n", fw.mmcu);
	printf("f_cpu_hz %u\n", (unsigned)avr->frequency);
	printf("spi_bytes_per_cycle %u\n", (unsigned)(LEGS * LL_SIZE));
	printf("sim_byte_period_us %.1f\n", sim_byte_us);
	printf("rx_to_first_cs_us %.1f\n", sim_rx_us);
	printf("sim_distribution_us %.1f\n", sim_dist_us);
	printf("sim_total_us %.1f\n", cycles_dist / us -
	       SIM_UART_BYTE_CYCLES / us);
	printf("sim_total_cycles %.0f\n", cycles_dist - SIM_UART_BYTE_CYCLES);
	printf("cpu_only_us %.1f\n", cpu_us);
	printf("real_distribution_us %.1f\n", real_us);
	printf("real_total_us %.1f\n", real_us + sim_rx_us);
	printf("paper_budget_us 850\n");
	printf("checks_failed %d\n", fails);
	return fails ? 1 : 0;
}
