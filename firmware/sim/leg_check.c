/* simavr smoke test of build/leg.elf: SPI slave, servo pulses, ADC, reflex. */
/*
 * Plays the master against the real ATmega8 image: selects it (SS = PB2),
 * clocks 6-byte transfers into its SPI, and checks
 * - the three pulse widths on PD5..PD7 equal the references, at 50 Hz,
 *   one channel at a time (the Timer1 software PWM, normal mode);
 * - the reply carries the potentiometers injected on ADC0..2 in mV (the
 *   .mmcu section's 5 V supply makes 2500 mV read as 512, trap 8);
 * - a foot switch closing in SWING blocks the leg and freezes its pulses
 *   until a RELEASE, and a corrupt transfer is dropped and reported.
 * Prints "key value" lines; exit status 0 when every check passed.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "avr_adc.h"
#include "avr_ioport.h"
#include "avr_spi.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "leg_link.h"
#include "ragno_protocol.h"

static avr_t *avr;
static avr_irq_t *spi_in, *ss_pin, *foot_pin;
static uint8_t last_out;
static avr_cycle_count_t rise[3];
static unsigned width[3], pulses[3], overlap;
static avr_cycle_count_t last_e0, period;
static uint8_t level;
static int fails;
/* while set, the largest distance of any pulse from want[] */
static int track;
static unsigned want[3];
static double worst_us;

static void check(int ok, const char *what)
{
	if (!ok) {
		fprintf(stderr, "leg_check: FAILED %s\n", what);
		fails++;
	}
}

static void no_sleep(avr_t *a, avr_cycle_count_t how_long)
{
	(void)a;
	(void)how_long;
}

static void run_us(double us)
{
	avr_cycle_count_t end = avr->cycle +
		(avr_cycle_count_t)(us * avr->frequency / 1e6);

	while (avr->cycle < end) {
		int st = avr_run(avr);

		if (st == cpu_Done || st == cpu_Crashed) {
			fprintf(stderr, "leg_check: AVR stopped (%d)\n", st);
			exit(2);
		}
	}
}

static void servo_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	int ch = (int)(intptr_t)param;

	(void)irq;
	if (value) {
		rise[ch] = avr->cycle;
		level |= (uint8_t)(1u << ch);
		if (level & (uint8_t)~(1u << ch))
			overlap++;
		if (ch == 0) {
			if (last_e0)
				period = avr->cycle - last_e0;
			last_e0 = avr->cycle;
		}
	} else if (level & (1u << ch)) {
		level &= (uint8_t)~(1u << ch);
		double w = (double)(avr->cycle - rise[ch]) * 1e6 /
			avr->frequency;

		width[ch] = (unsigned)w;
		pulses[ch]++;
		if (track && fabs(w - want[ch]) > worst_us)
			worst_us = fabs(w - want[ch]);
	}
}

static void spi_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	last_out = (uint8_t)value;
}

/*
 * One select window at the master's real pace (hal_avr_master.c): first
 * clock LL_SELECT_US after SS falls, 8 us a byte at 1 MHz, LL_GAP_US
 * between bytes, SS back up right after the last one. simavr hands the
 * slave a whole byte at once, so the byte the leg shifts out is sampled
 * from its SPDR when that byte *starts*; a reload that came later than the
 * gap counts in late_reloads.
 */
static unsigned late_reloads;
#define SPDR_DATA 0x2F		/* SPDR (I/O 0x0F) in data space */

static void transfer(const uint8_t *out, uint8_t *in, int n)
{
	int i;

	avr_raise_irq(ss_pin, 0);
	run_us(LL_SELECT_US);
	for (i = 0; i < n; i++) {
		uint8_t at_start = avr->data[SPDR_DATA];

		run_us(8);
		avr_raise_irq(spi_in, out[i]);
		in[i] = last_out;
		if (in[i] != at_start)
			late_reloads++;
		if (i + 1 < n)
			run_us(LL_GAP_US);
	}
	run_us(1);
	avr_raise_irq(ss_pin, 1);
	/* The master comes back to a leg after the five others at the
	 * earliest (~0.5 ms); the leg turns a transfer around well within
	 * that (~0.2 ms: take, apply, reply). */
	run_us(500);
}

static void command(uint8_t mode, uint16_t r0, uint16_t r1, uint16_t r2,
		    ll_reply_t *reply, int *reply_ok)
{
	ll_cmd_t c = {mode, 0, 0, {r0, r1, r2}};
	uint8_t out[LL_SIZE], in[LL_SIZE];

	ll_pack_cmd(&c, out);
	transfer(out, in, LL_SIZE);
	*reply_ok = ll_unpack_reply(in, reply);
}

int main(int argc, char **argv)
{
	elf_firmware_t fw;
	avr_ioport_external_t ext;
	ll_reply_t r;
	int ok, ch;
	uint8_t bad[LL_SIZE], in[LL_SIZE];

	if (argc < 2) {
		fprintf(stderr, "usage: leg_check build/leg.elf\n");
		return 2;
	}
	memset(&fw, 0, sizeof(fw));
	if (elf_read_firmware(argv[1], &fw) || !fw.mmcu[0])
		return 2;
	avr = avr_make_mcu_by_name(fw.mmcu);
	if (!avr)
		return 2;
	avr_init(avr);
	avr_load_firmware(avr, &fw);
	avr->sleep = no_sleep;

	spi_in = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0),
					      SPI_IRQ_OUTPUT), spi_hook, 0);
	for (ch = 0; ch < 3; ch++)
		avr_irq_register_notify(avr_io_getirq(avr,
			AVR_IOCTL_IOPORT_GETIRQ('D'), 5 + ch), servo_hook,
			(void *)(intptr_t)ch);
	/* trap 5: inputs driven from here must be declared external, or the
	 * firmware's own PORT/DDR writes overwrite them */
	memset(&ext, 0, sizeof(ext));
	ext.name = 'B';
	ext.mask = 1 << 2;
	ext.value = 1 << 2;
	avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('B'), &ext);
	ext.name = 'D';
	ext.mask = 1 << 2;
	ext.value = 1 << 2;
	avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('D'), &ext);
	ss_pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 2);
	foot_pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2);
	avr_raise_irq(ss_pin, 1);
	avr_raise_irq(foot_pin, 1);	/* switch open (pull-up) */
	avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0),
		      2500);
	avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC1),
		      1000);
	avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC2),
		      4995);

	run_us(30000);
	check(pulses[0] == 0, "no pulses before the first references");
	command(RP_REFLEX_MODE_SWING, 1200, 1500, 1900, &r, &ok);
	check(ok, "first reply valid");
	check(ok && (r.status & LL_ST_NO_REFS), "first reply: no refs yet");
	run_us(60000);
	printf("width_us %u %u %u\n", width[0], width[1], width[2]);
	printf("period_us %u\n",
	       (unsigned)(period * 1000000u / avr->frequency));
	check(width[0] >= 1199 && width[0] <= 1201, "pulse 0 = 1200 us");
	check(width[1] >= 1499 && width[1] <= 1501, "pulse 1 = 1500 us");
	check(width[2] >= 1899 && width[2] <= 1901, "pulse 2 = 1900 us");
	/* the ISR's entry latency varies by a few cycles: +-1 us */
	check(period * 1000000u / avr->frequency >= 19998 &&
	      period * 1000000u / avr->frequency <= 20001, "50 Hz frame");
	check(!overlap, "one channel at a time");

	command(RP_REFLEX_MODE_SWING, 1200, 1500, 1900, &r, &ok);
	printf("pots %u %u %u\n", r.pot[0], r.pot[1], r.pot[2]);
	check(ok && r.pot[0] >= 510 && r.pot[0] <= 513, "ADC0 2500 mV = 512");
	check(ok && r.pot[1] >= 203 && r.pot[1] <= 206, "ADC1 1000 mV = 204");
	check(ok && r.pot[2] >= 1021, "ADC2 4995 mV = 1023");
	check(ok && !(r.status & (LL_ST_NO_REFS | LL_ST_RELAXED)),
	      "second reply: driving");

	/* touchdown during swing: blocked, references frozen */
	avr_raise_irq(foot_pin, 0);
	run_us(1000);
	command(RP_REFLEX_MODE_SWING, 2000, 2000, 2000, &r, &ok);
	check(ok && (r.status & LL_ST_BLOCKED) && (r.status & LL_ST_FOOT),
	      "blocked by the foot switch");
	run_us(45000);
	check(width[0] >= 1199 && width[0] <= 1201, "frozen while blocked");
	command(RP_REFLEX_MODE_RELEASE, 1000, 1000, 1000, &r, &ok);
	run_us(45000);
	check(width[0] >= 999 && width[0] <= 1001, "released: follows again");
	command(RP_REFLEX_MODE_STANCE, 1000, 1000, 1000, &r, &ok);
	check(ok && !(r.status & LL_ST_BLOCKED), "block cleared");

	/* a corrupt transfer is dropped and reported in the next reply */
	{
		ll_cmd_t c = {0, 0, 0, {2400, 2400, 2400}};

		ll_pack_cmd(&c, bad);
		bad[2] ^= 0x10;
		transfer(bad, in, LL_SIZE);
	}
	command(RP_REFLEX_MODE_STANCE, 1000, 1000, 1000, &r, &ok);
	check(ok && (r.status & LL_ST_RX_ERROR), "corrupt transfer reported");
	run_us(45000);
	check(width[0] >= 999 && width[0] <= 1001, "corrupt refs not used");
	/* Jitter: 400 transfers at pseudo-random phases against the servo
	 * frame, same references, so every pulse should be exactly them. */
	{
		uint32_t lcg = 12345;
		int k, rx_err = 0;

		command(RP_REFLEX_MODE_STANCE, 1300, 1600, 1900, &r, &ok);
		run_us(45000);
		want[0] = 1300;
		want[1] = 1600;
		want[2] = 1900;
		track = 1;
		for (k = 0; k < 400; k++) {
			command(RP_REFLEX_MODE_STANCE, 1300, 1600, 1900, &r,
				&ok);
			if (!ok || (r.status & LL_ST_RX_ERROR))
				rx_err++;
			lcg = lcg * 1103515245u + 12345u;
			run_us(100 + (lcg >> 16) % 2900);
		}
		track = 0;
		printf("stress_transfers 400\n");
		printf("stress_link_errors %d\n", rx_err);
		printf("late_reloads %u\n", late_reloads);
		printf("worst_pulse_error_us %.2f\n", worst_us);
		check(rx_err == 0, "no link errors under stress");
		check(late_reloads == 0, "every reply byte reloaded in time");
		check(worst_us < 8.0, "pulse error under one deadband");
	}
	printf("checks_failed %d\n", fails);
	return fails ? 1 : 0;
}
