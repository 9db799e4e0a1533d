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

#include <avr_adc.h>
#include <avr_ioport.h>
#include <avr_spi.h>
#include <sim_avr.h>
#include <sim_elf.h>

#include "leg_link.h"
#include "ragno_protocol.h"

#define JOINTS RP_JOINTS_PER_LEG
/* The leg's pins (hal_avr_leg.c). */
#define SERVO_PORT 'D'		/* servos on PD5..PD7 */
#define SERVO_PIN0 5
#define SS_PORT 'B'		/* SPI slave select PB2 */
#define SS_PIN 2
#define FOOT_PORT 'D'		/* foot switch PD2, low = closed */
#define FOOT_PIN 2
#define SPDR_DATA 0x2F		/* SPDR (I/O 0x0F) in data space */

/* The master's pace (hal_avr_master.c): 8 SCK periods at 1 MHz a byte,
 * SS up 1 us after the last byte, back to this leg after the five others
 * at the earliest (~0.5 ms; the leg turns a transfer around in ~0.2 ms:
 * take, apply, reply). */
#define BYTE_US 8
#define DESELECT_US 1
#define NEXT_SELECT_US 500

/* Simulated waits, us. */
#define BOOT_US 30000		/* a leg without references stays silent */
#define PULSES_US 60000		/* three 20 ms servo frames */
#define FRAMES_US 45000		/* an order waits at most one frame */
#define TOUCH_US 1000		/* the switch is read */

#define PULSE_TOL_US 1		/* widths are exact to the us */
/* The ISR's entry latency varies by a few cycles. */
#define FRAME_MIN_US 19998
#define FRAME_MAX_US 20001
#define DEADBAND_US 8.0		/* HS-645MG */

/* Potentiometer inputs in mV and what the 10-bit ADC must read, with the
 * .mmcu section's 5 V reference. */
static const struct {
	unsigned mv, lo, hi;
	const char *what;
} pot_in[JOINTS] = {
	{ 2500, 510, 513, "ADC0 2500 mV = 512" },
	{ 1000, 203, 206, "ADC1 1000 mV = 204" },
	{ 4995, 1021, RP_ADC_MAX, "ADC2 4995 mV = 1023" },
};

/* References sent by the checks, us. */
static const uint16_t refs_first[JOINTS] = { 1200, 1500, 1900 };
static const uint16_t refs_blocked[JOINTS] = { 2000, 2000, 2000 };
static const uint16_t refs_low[JOINTS] = { 1000, 1000, 1000 };
static const uint16_t refs_corrupt[JOINTS] = { 2400, 2400, 2400 };
static const uint16_t refs_stress[JOINTS] = { 1300, 1600, 1900 };
#define CORRUPT_BYTE 2		/* a bit flipped in the corrupt transfer */
#define CORRUPT_BIT 0x10

/* Stress: transfers at pseudo-random phases against the servo frame. */
#define STRESS_TRANSFERS 400
#define STRESS_SEED 12345u
#define LCG_MUL 1103515245u
#define LCG_ADD 12345u
#define STRESS_MIN_US 100
#define STRESS_SPREAD_US 2900

static avr_t *avr;
static avr_irq_t *spi_in, *ss_pin, *foot_pin;
static uint8_t last_out;
static avr_cycle_count_t rise[JOINTS];
static unsigned width[JOINTS], pulses[JOINTS], overlap;
static avr_cycle_count_t last_e0, period;
static uint8_t level;
static int fails;
/* while set, the largest distance of any pulse from want[] */
static int track;
static unsigned want[JOINTS];
static double worst_us;
static unsigned late_reloads;

static void check(int ok, const char *what)
{
	if (!ok) {
		fprintf(stderr, "leg_check: FAILED %s\n", what);
		fails++;
	}
}

/* A measured width equals a reference. */
static int near(unsigned w, unsigned ref)
{
	return w + PULSE_TOL_US >= ref && w <= ref + PULSE_TOL_US;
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
 * clock LL_SELECT_US after SS falls, BYTE_US a byte, LL_GAP_US between
 * bytes, SS back up right after the last one. simavr hands the slave a
 * whole byte at once, so the byte the leg shifts out is sampled from its
 * SPDR when that byte *starts*; a reload that came later than the gap
 * counts in late_reloads.
 */
static void transfer(const uint8_t *out, uint8_t *in, int n)
{
	int i;

	avr_raise_irq(ss_pin, 0);
	run_us(LL_SELECT_US);
	for (i = 0; i < n; i++) {
		uint8_t at_start = avr->data[SPDR_DATA];

		run_us(BYTE_US);
		avr_raise_irq(spi_in, out[i]);
		in[i] = last_out;
		if (in[i] != at_start)
			late_reloads++;
		if (i + 1 < n)
			run_us(LL_GAP_US);
	}
	run_us(DESELECT_US);
	avr_raise_irq(ss_pin, 1);
	run_us(NEXT_SELECT_US);
}

static void command(uint8_t mode, const uint16_t *refs, ll_reply_t *reply,
		    int *reply_ok)
{
	ll_cmd_t c = {mode, 0, 0, {refs[0], refs[1], refs[2]}};
	uint8_t out[LL_SIZE], in[LL_SIZE];

	ll_pack_cmd(&c, out);
	transfer(out, in, LL_SIZE);
	*reply_ok = ll_unpack_reply(in, reply);
}

/* A pin driven from here (trap 5: declared external, or the firmware's own
 * PORT/DDR writes overwrite it), high to start with. */
static avr_irq_t *input_pin(char port, int pin)
{
	avr_ioport_external_t ext;

	memset(&ext, 0, sizeof(ext));
	ext.name = port;
	ext.mask = (uint8_t)(1 << pin);
	ext.value = (uint8_t)(1 << pin);
	avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(port), &ext);
	return avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), pin);
}

/* Loads the image and wires SPI, servo pins, SS, foot switch and ADC. */
static int load(const char *elf)
{
	elf_firmware_t fw;
	int ch;

	memset(&fw, 0, sizeof(fw));
	if (elf_read_firmware(elf, &fw) || !fw.mmcu[0])
		return -1;
	avr = avr_make_mcu_by_name(fw.mmcu);
	if (!avr)
		return -1;
	avr_init(avr);
	avr_load_firmware(avr, &fw);
	avr->sleep = no_sleep;

	spi_in = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0),
					      SPI_IRQ_OUTPUT), spi_hook, 0);
	for (ch = 0; ch < JOINTS; ch++)
		avr_irq_register_notify(avr_io_getirq(avr,
			AVR_IOCTL_IOPORT_GETIRQ(SERVO_PORT), SERVO_PIN0 + ch),
			servo_hook, (void *)(intptr_t)ch);
	ss_pin = input_pin(SS_PORT, SS_PIN);
	foot_pin = input_pin(FOOT_PORT, FOOT_PIN);
	avr_raise_irq(ss_pin, 1);
	avr_raise_irq(foot_pin, 1);	/* switch open (pull-up) */
	for (ch = 0; ch < JOINTS; ch++)
		avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ,
					    ADC_IRQ_ADC0 + ch), pot_in[ch].mv);
	return 0;
}

/* The first references: pulses on every channel, at 50 Hz, one at a time;
 * then the potentiometers in the next reply. */
static void check_pulses_and_pots(void)
{
	ll_reply_t r;
	int ok;
	unsigned frame_us;

	run_us(BOOT_US);
	check(pulses[0] == 0, "no pulses before the first references");
	command(RP_REFLEX_MODE_SWING, refs_first, &r, &ok);
	check(ok, "first reply valid");
	check(ok && (r.status & LL_ST_NO_REFS), "first reply: no refs yet");
	run_us(PULSES_US);
	frame_us = (unsigned)(period * 1000000u / avr->frequency);
	printf("width_us %u %u %u\n", width[0], width[1], width[2]);
	printf("period_us %u\n", frame_us);
	check(near(width[0], refs_first[0]), "pulse 0 = 1200 us");
	check(near(width[1], refs_first[1]), "pulse 1 = 1500 us");
	check(near(width[2], refs_first[2]), "pulse 2 = 1900 us");
	check(frame_us >= FRAME_MIN_US && frame_us <= FRAME_MAX_US,
	      "50 Hz frame");
	check(!overlap, "one channel at a time");

	command(RP_REFLEX_MODE_SWING, refs_first, &r, &ok);
	printf("pots %u %u %u\n", r.pot[0], r.pot[1], r.pot[2]);
	for (int j = 0; j < JOINTS; j++)
		check(ok && r.pot[j] >= pot_in[j].lo &&
		      r.pot[j] <= pot_in[j].hi, pot_in[j].what);
	check(ok && !(r.status & (LL_ST_NO_REFS | LL_ST_RELAXED)),
	      "second reply: driving");
}

/* Touchdown during swing: blocked, references frozen until RELEASE. */
static void check_reflex(void)
{
	ll_reply_t r;
	int ok;

	avr_raise_irq(foot_pin, 0);
	run_us(TOUCH_US);
	command(RP_REFLEX_MODE_SWING, refs_blocked, &r, &ok);
	check(ok && (r.status & LL_ST_BLOCKED) && (r.status & LL_ST_FOOT),
	      "blocked by the foot switch");
	run_us(FRAMES_US);
	check(near(width[0], refs_first[0]), "frozen while blocked");
	command(RP_REFLEX_MODE_RELEASE, refs_low, &r, &ok);
	run_us(FRAMES_US);
	check(near(width[0], refs_low[0]), "released: follows again");
	command(RP_REFLEX_MODE_STANCE, refs_low, &r, &ok);
	check(ok && !(r.status & LL_ST_BLOCKED), "block cleared");
}

/* A corrupt transfer is dropped and reported in the next reply. */
static void check_corrupt(void)
{
	ll_cmd_t c = {0, 0, 0, {refs_corrupt[0], refs_corrupt[1],
				refs_corrupt[2]}};
	uint8_t bad[LL_SIZE], in[LL_SIZE];
	ll_reply_t r;
	int ok;

	ll_pack_cmd(&c, bad);
	bad[CORRUPT_BYTE] ^= CORRUPT_BIT;
	transfer(bad, in, LL_SIZE);
	command(RP_REFLEX_MODE_STANCE, refs_low, &r, &ok);
	check(ok && (r.status & LL_ST_RX_ERROR), "corrupt transfer reported");
	run_us(FRAMES_US);
	check(near(width[0], refs_low[0]), "corrupt refs not used");
}

/* Jitter: transfers at pseudo-random phases against the servo frame, same
 * references, so every pulse should be exactly them. */
static void check_stress(void)
{
	uint32_t lcg = STRESS_SEED;
	int k, ok, rx_err = 0;
	ll_reply_t r;

	command(RP_REFLEX_MODE_STANCE, refs_stress, &r, &ok);
	run_us(FRAMES_US);
	for (k = 0; k < JOINTS; k++)
		want[k] = refs_stress[k];
	track = 1;
	for (k = 0; k < STRESS_TRANSFERS; k++) {
		command(RP_REFLEX_MODE_STANCE, refs_stress, &r, &ok);
		if (!ok || (r.status & LL_ST_RX_ERROR))
			rx_err++;
		lcg = lcg * LCG_MUL + LCG_ADD;
		run_us(STRESS_MIN_US + (lcg >> 16) % STRESS_SPREAD_US);
	}
	track = 0;
	printf("stress_transfers %d\n", STRESS_TRANSFERS);
	printf("stress_link_errors %d\n", rx_err);
	printf("late_reloads %u\n", late_reloads);
	printf("worst_pulse_error_us %.2f\n", worst_us);
	check(rx_err == 0, "no link errors under stress");
	check(late_reloads == 0, "every reply byte reloaded in time");
	check(worst_us < DEADBAND_US, "pulse error under one deadband");
}

int main(int argc, char **argv)
{
	if (argc < 2) {
		fprintf(stderr, "usage: leg_check build/leg.elf\n");
		return 2;
	}
	if (load(argv[1]))
		return 2;
	check_pulses_and_pots();
	check_reflex();
	check_corrupt();
	check_stress();
	printf("checks_failed %d\n", fails);
	return fails ? 1 : 0;
}
