/*
 * Full-step drive for a bipolar motor through an H-bridge (an L298N: pins 1-2 drive
 * bridge A, pins 3-4 bridge B). Four-wire sequence, one row per step:
 *   step 0: 1010   step 1: 0110   step 2: 0101   step 3: 1001
 * i.e. phase A +, - , -, + and phase B +, +, -, - : both phases always energised, the
 * field turning 90 electrical degrees (one full step) per row. Two-wire sequence (with
 * the inverting transistors of the two-wire circuit): 01, 11, 10, 00.
 */
#include "Arduino.h"
#include "Stepper.h"
#include "core_internal.h"

static const unsigned char FOUR_WIRE[4] = {0x5, 0x6, 0xA, 0x9};  /* bit0 = pin 1 */
static const unsigned char TWO_WIRE[4] = {0x2, 0x3, 0x1, 0x0};

Stepper::Stepper(int number_of_steps, int pin_1, int pin_2)
    : step_delay_us_(0), number_of_steps_(number_of_steps), step_number_(0), pin_count_(2),
      pins_{pin_1, pin_2, -1, -1}, last_step_cycle_(0), started_(false)
{
}

Stepper::Stepper(int number_of_steps, int pin_1, int pin_2, int pin_3, int pin_4)
    : step_delay_us_(0), number_of_steps_(number_of_steps), step_number_(0), pin_count_(4),
      pins_{pin_1, pin_2, pin_3, pin_4}, last_step_cycle_(0), started_(false)
{
}

void Stepper::setSpeed(long what_speed)
{
    if (what_speed <= 0 || number_of_steps_ <= 0)
        return;
    step_delay_us_ = 60UL * 1000UL * 1000UL / (unsigned long)number_of_steps_
                     / (unsigned long)what_speed;
}

uint32_t Stepper::step_cycles(void) const
{
    return (uint32_t)step_delay_us_ * (F_CPU / 1000000UL);
}

void Stepper::output(unsigned pattern)
{
    /* The coil pins on one GPIO port change in a single BSRR write, so the bridge inputs
       switch together: pin by pin, a step would pass through brake or coast states for a
       few cycles (and the simulated plant would restart its integration at each one).
       A PWM pin, or one on another port, still goes through digitalWrite. */
    uint32_t port = 0, set_reset = 0;
    for (int i = 0; i < pin_count_; i++) {
        unsigned level = (pattern >> i) & 1u;
        const struct PinInfo *p = arduino_pin((uint8_t)pins_[i]);
        if (p && !p->pwm_block && (port == 0 || p->gpio_base == port)) {
            uint32_t bit = 1u << p->gpio_bit;
            port = p->gpio_base;
            set_reset |= level ? bit : bit << 16;
        } else {
            digitalWrite((uint8_t)pins_[i], level);
        }
    }
    if (port)
        REG32(port + GPIO_BSRR) = set_reset;
}

void Stepper::step_motor(int this_step)
{
    output(pin_count_ == 4 ? FOUR_WIRE[this_step] : TWO_WIRE[this_step]);
}

void Stepper::step(int steps_to_move)
{
    if (!started_) {
        /* The pins become outputs on first use, so constructing a global does no I/O
           before the core has started. */
        for (int i = 0; i < pin_count_; i++)
            pinMode((uint8_t)pins_[i], OUTPUT);
        started_ = true;
        last_step_cycle_ = arduino_cycles() - step_cycles();
    }
    int direction = steps_to_move > 0 ? 1 : -1;
    int left = steps_to_move > 0 ? steps_to_move : -steps_to_move;
    while (left > 0) {
        uint32_t due = last_step_cycle_ + step_cycles();
        if (arduino_sleep_until_cycle(due))
            last_step_cycle_ = due;
        else
            last_step_cycle_ = arduino_cycles();   /* late (a slow caller): step now */
        step_number_ += direction;
        if (step_number_ == number_of_steps_)
            step_number_ = 0;
        else if (step_number_ < 0)
            step_number_ = number_of_steps_ - 1;
        step_motor(step_number_ % 4);
        left--;
    }
}
